//! Context objectives: losses on the contexts `z` of a batch beyond the policy gradient, each
//! with its own head. One trait; [`build`] is the one place they are registered from the
//! config. Each adds `weight · L(z)` to the loss, accumulates `dL/dz` (which then flows into
//! the encoder) and its own parameter gradients.

pub mod dynamics_decoder;
pub mod param_regression;

use crate::config::Config;
use crate::nn::{Mat, Mlp, Params};
use crate::rng::Rng;

/// What an objective sees of a batch.
#[derive(Debug, Clone, Copy)]
pub struct ContextBatch<'a> {
    /// `(B, latent_dim)`: one context per episode.
    pub z: &'a Mat,
    /// Training-variant index of each episode.
    pub variant: &'a [usize],
    /// The standardised hidden parameters of each episode, `(B, k)`.
    pub hidden: &'a Mat,
    /// The probes in the plain layout, `(B, probe_steps · 9)`: per transition
    /// `[state / OBS_SCALE, action ±1, (next − state) / DELTA_SCALE]`.
    pub probes: &'a Mat,
}

/// A loss on the contexts with its own learnable head.
pub trait ContextObjective: Params + std::fmt::Debug + Send + Sync {
    /// The name it is logged and checkpointed under.
    fn name(&self) -> &'static str;

    /// `weight · L` over the batch; accumulates the head's gradients and adds `dL/dz` into
    /// `dz` (`(B, latent_dim)`).
    fn loss_and_backward(&mut self, batch: &ContextBatch, dz: &mut Mat) -> f64;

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

/// The objectives a config asks for, initialised from `rng` (after the agent), in a fixed order.
pub fn build(
    config: &Config,
    hidden_params: usize,
    rng: &mut Rng,
) -> Vec<Box<dyn ContextObjective>> {
    let mut out: Vec<Box<dyn ContextObjective>> = Vec::new();
    let t = &config.train;
    if t.aux_weight > 0.0 {
        out.push(Box::new(param_regression::ParamRegression::new(
            config.agent.latent_dim,
            hidden_params,
            t.aux_weight,
            rng,
        )));
    }
    if t.decoder_weight > 0.0 {
        out.push(Box::new(dynamics_decoder::DynamicsDecoder::new(
            config.agent.latent_dim,
            &t.decoder_hidden,
            config.agent.activation,
            t.decoder_weight,
            rng,
        )));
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
