//! Context warm-up: for the first `train.context_warmup_updates` updates, extra optimizer steps
//! on the context objectives alone (decoder, parameter regression) — encoder and heads, with
//! an Adam of their own — on the batch just collected. The policy is untouched; the encoder
//! starts carrying the dynamics before the policy gradient has anything to say about them.

use super::{clip_and_step, EpisodeInfo, Learner};
use crate::agent::{Agent, EncoderCache};
use crate::config::TrainConfig;
use crate::error::{Error, Result};
use crate::nn::{Adam, Mat, Params};
use crate::objectives::{ContextBatch, ContextGrad, ContextObjective, Posterior};
use crate::rollout::EpisodeBatch;

/// Buffers of the warm-up steps.
#[derive(Debug, Clone, Default)]
pub struct Warmup {
    cache: EncoderCache,
    z: Mat,
    grad: ContextGrad,
}

impl Warmup {
    /// Whether update number `update` (1-based) warms up.
    pub fn due(cfg: &TrainConfig, update: usize) -> bool {
        cfg.context_warmup_steps > 0 && update <= cfg.context_warmup_updates
    }

    /// `context_warmup_steps` steps of the objectives' loss on `batch`.
    /// `learner.adam` is the warm-up's own optimizer; the policy is not touched.
    pub fn run(
        &mut self,
        learner: &mut Learner,
        batch: &EpisodeBatch,
        episodes: &EpisodeInfo,
        cfg: &TrainConfig,
        update: usize,
    ) -> Result<()> {
        let Learner {
            agent,
            objectives,
            adam,
            ..
        } = learner;
        for _ in 0..cfg.context_warmup_steps {
            if let Some(e) = agent.encoder_mut() {
                e.zero_grad();
            }
            objectives.iter_mut().for_each(|o| o.zero_grad());
            // The same ε as the rollout's (and the loss's) for a probabilistic encoder.
            let z = agent.encode(&batch.features, batch.noise(), &mut self.cache);
            self.z.copy_from(z);
            self.grad.dz.set_shape(self.z.rows(), self.z.cols());
            self.grad.dz.fill(0.0);
            let posterior = agent.posterior(&self.cache);
            let context = ContextBatch {
                z: &self.z,
                variant: episodes.variant,
                hidden: episodes.hidden,
                probes: &batch.probe_features,
                posterior: posterior.map(|(mu, sigma)| Posterior { mu, sigma }),
            };
            self.grad.clear_posterior(&context);
            let loss: f64 = objectives
                .iter_mut()
                .map(|o| o.loss_and_backward(&context, &mut self.grad))
                .sum();
            if let Some(encoder) = agent.encoder_mut() {
                encoder.backward(
                    &batch.features,
                    &mut self.cache,
                    &self.grad.dz,
                    self.grad.posterior(),
                );
            }
            if !loss.is_finite() {
                return Err(Error::Diverged(format!(
                    "update {update}: the context warm-up loss is {loss}"
                )));
            }
            let mut nets: Vec<&mut dyn Params> = Vec::new();
            if let Some(e) = agent.encoder_mut() {
                nets.push(e);
            }
            nets.extend(objectives.iter_mut().map(|o| o as &mut dyn Params));
            clip_and_step(&mut nets, adam, cfg.grad_clip, update)?;
        }
        Ok(())
    }

    /// The warm-up optimizer for `agent` and `objectives` (their parameter count); none when
    /// the warm-up is off or has nothing to train (a context-free run builds no objectives).
    pub fn adam(
        cfg: &TrainConfig,
        agent: &Agent,
        objectives: &[Box<dyn ContextObjective>],
    ) -> Option<Adam> {
        let n = agent.encoder().map_or(0, |e| e.num_params())
            + objectives.iter().map(|o| o.num_params()).sum::<usize>();
        (cfg.context_warmup_steps > 0 && cfg.context_warmup_updates > 0 && !objectives.is_empty())
            .then(|| Adam::new(cfg.learning_rate, n))
    }
}
