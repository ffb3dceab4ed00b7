//! The agent: a context encoder ([`encoder`], probe → `z`), a policy on the state and `z`
//! ([`policy`]) and the action sampler ([`sampler`]).
//!
//! By construction the agent never sees a variant's parameters: its inputs are probe features
//! ([`crate::data::probe`]) and observations, nothing else.

pub mod encoder;
pub mod policy;
pub mod sampler;

pub use encoder::{Encoder, EncoderCache};
pub use policy::{Policy, NUM_ACTIONS, OBS_DIM};
pub use sampler::{choose, ActionMode};

use crate::config::{AgentConfig, ContextKind};
use crate::nn::{Activation, Mat, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// Encoder and policy, trained jointly.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub encoder: Encoder,
    pub policy: Policy,
    probe_steps: usize,
    context: ContextKind,
}

/// Forward-pass caches of both networks (one per concurrent use).
#[derive(Debug, Clone, Default)]
pub struct AgentCache {
    pub encoder: EncoderCache,
    pub policy: MlpCache,
}

impl Agent {
    /// Fresh networks, encoder first then policy from the same generator; the last layers start
    /// scaled by `cfg.encoder_head_init` and `policy_head_init`.
    pub fn new(cfg: &AgentConfig, policy_head_init: f64, rng: &mut Rng) -> Agent {
        let encoder = Encoder::flat(
            cfg.probe_steps,
            &cfg.encoder_hidden,
            cfg.latent_dim,
            cfg.activation,
            cfg.encoder_head_init,
            rng,
        );
        let policy = Policy::new(
            cfg.latent_dim,
            &cfg.policy_hidden,
            cfg.activation,
            policy_head_init,
            rng,
        );
        Agent {
            encoder,
            policy,
            probe_steps: cfg.probe_steps,
            context: cfg.context,
        }
    }

    /// True for the context-free baseline (`agent.context = "none"`).
    pub fn context_free(&self) -> bool {
        self.context == ContextKind::None
    }

    pub fn probe_steps(&self) -> usize {
        self.probe_steps
    }

    pub fn latent_dim(&self) -> usize {
        self.encoder.latent_dim()
    }

    pub fn activation(&self) -> Activation {
        self.policy.net.activation
    }

    pub fn new_cache(&self) -> AgentCache {
        AgentCache {
            encoder: self.encoder.new_cache(),
            policy: self.policy.new_cache(),
        }
    }

    /// Contexts `(B, latent_dim)` for a batch of probe features `(B, probe_steps · 9)`; all
    /// zero for the context-free baseline.
    pub fn encode<'c>(&self, features: &Mat, cache: &'c mut EncoderCache) -> &'c Mat {
        assert_eq!(
            features.cols(),
            self.encoder.input_width(),
            "encoder input width"
        );
        self.encoder.forward(features.view(), cache);
        if self.context_free() {
            cache.output_mut().fill(0.0);
        }
        cache.output()
    }

    /// Every network, by name, in parameter order (what a checkpoint stores).
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        let mut nets = self.encoder.networks();
        nets.push(("policy", &self.policy.net));
        nets
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        let mut nets = self.encoder.networks_mut();
        nets.push(("policy", &mut self.policy.net));
        nets
    }
}

impl Params for Agent {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.encoder.visit_mut(f);
        self.policy.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.encoder.visit(f);
        self.policy.visit(f);
    }
}
