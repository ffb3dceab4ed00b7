//! Learning algorithms: given a batch of episodes collected by the trainer, compute the loss,
//! its gradients and take optimizer steps. One enum, one variant per algorithm
//! ([`reinforce`], [`ppo`], [`sac`]), chosen by `train.algorithm`, and [`maml`]'s meta-update
//! for `agent.method = "maml"`; the trainer only calls [`Algorithm::update`].

pub mod maml;
pub mod ppo;
pub mod reinforce;
pub mod sac;
pub mod warmup;

use crate::agent::Agent;
use crate::config::AlgorithmKind;
use crate::error::{Error, Result};
use crate::nn::{clip_grad_norm, Adam, Mlp, Params};
use crate::objectives::{ContextBatch, ContextGrad, ContextObjective, Posterior};
use crate::rng::Rng;

pub use ppo::{ppo_loss_and_backward, Ppo, PpoBatch, PpoWorkspace};
pub use reinforce::{loss_and_backward, LossStats, LossWorkspace, PgBatch, Reinforce};
pub use warmup::Warmup;

/// Everything an optimizer step changes.
pub struct Learner<'a> {
    pub agent: &'a mut Agent,
    pub objectives: &'a mut [Box<dyn ContextObjective>],
    pub adam: &'a mut Adam,
    /// PPO's value head with its own optimizer (`None` for REINFORCE and the warm-up).
    pub critic: Option<Critic<'a>>,
}

/// A value head and its optimizer: clipped and stepped apart from the agent, so the value
/// loss's scale (returns of up to ~90) never shrinks the policy's clipped step.
pub struct Critic<'a> {
    pub net: &'a mut Mlp,
    pub adam: &'a mut Adam,
}

impl Learner<'_> {
    pub fn zero_grad(&mut self) {
        self.agent.zero_grad();
        self.objectives.iter_mut().for_each(|o| o.zero_grad());
        if let Some(c) = self.critic.as_mut() {
            c.net.zero_grad();
        }
    }

    /// Clip the global gradient norm to `max_norm` and take one Adam step over the agent and
    /// then every objective's head; returns the norm before clipping. A NaN or infinity in the
    /// gradients or the new parameters stops training, naming `update`.
    pub fn step(&mut self, max_norm: f64, update: usize) -> Result<f64> {
        let mut nets: Vec<&mut dyn Params> = vec![&mut *self.agent];
        nets.extend(self.objectives.iter_mut().map(|o| o as &mut dyn Params));
        let norm = clip_and_step(&mut nets, self.adam, max_norm, update)?;
        if let Some(c) = self.critic.as_mut() {
            clip_and_step(&mut [&mut *c.net], c.adam, max_norm, update)?;
        }
        Ok(norm)
    }
}

/// Clip the global gradient norm of `nets` to `max_norm` and take one Adam step; returns the
/// norm before clipping. A NaN or infinity in the gradients or the new parameters is
/// [`Error::Diverged`], naming `update`.
pub fn clip_and_step(
    nets: &mut [&mut dyn Params],
    adam: &mut Adam,
    max_norm: f64,
    update: usize,
) -> Result<f64> {
    let grad_norm = clip_grad_norm(nets, max_norm);
    if !grad_norm.is_finite() {
        return Err(Error::Diverged(format!(
            "update {update}: the gradient norm is {grad_norm}"
        )));
    }
    adam.step(nets);
    if !nets.iter().all(|n| n.all_finite()) {
        return Err(Error::Diverged(format!(
            "update {update}: a parameter became NaN or infinite"
        )));
    }
    Ok(grad_norm)
}

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateStats {
    pub loss: LossStats,
    pub grad_norm: f64,
}

/// The learning algorithm of a run, with its scratch buffers.
#[derive(Debug, Clone)]
pub enum Algorithm {
    Reinforce(Box<Reinforce>),
    Ppo(Box<Ppo>),
    /// SAC owns its critics, temperature and replay buffer.
    Sac(Box<sac::Sac>),
    /// First-order MAML (`agent.method = "maml"`): collects its own episodes, per task.
    Maml(Box<maml::Maml>),
}

/// What one update learns from.
pub enum Experience<'a, 'b> {
    /// The trainer's batch of `episodes_per_update` episodes (REINFORCE, PPO, SAC).
    Batch {
        batch: &'a mut crate::rollout::EpisodeBatch,
        episodes: &'a EpisodeInfo<'b>,
    },
    /// The training variants, whose episodes the algorithm collects itself (MAML's inner and
    /// outer loops).
    Tasks(&'a [crate::config::ResolvedVariant]),
}

impl Algorithm {
    /// The algorithm a config asks for (the one registration point), for `agent` and `seed`.
    pub fn new(config: &crate::config::Config, agent: &Agent, seed: u64) -> Algorithm {
        if config.agent.method == crate::config::Method::Maml {
            // Its inner and outer losses are REINFORCE's (validated: train.algorithm).
            return Algorithm::Maml(Box::default());
        }
        match config.train.algorithm {
            AlgorithmKind::Reinforce => Algorithm::Reinforce(Box::default()),
            AlgorithmKind::Ppo => Algorithm::Ppo(Box::default()),
            AlgorithmKind::Sac => Algorithm::Sac(Box::new(sac::Sac::new(config, agent, seed))),
        }
    }

    /// Whether training must keep every episode's transitions for the update
    /// ([`crate::rollout::EpisodeBatch::history`]).
    pub fn reads_transitions(&self) -> bool {
        matches!(self, Algorithm::Sac(s) if s.reads_transitions())
    }

    /// Whether [`Algorithm::update`] takes [`Experience::Tasks`] (it collects its own
    /// episodes) rather than the trainer's batch.
    pub fn collects_its_own_episodes(&self) -> bool {
        matches!(self, Algorithm::Maml(_))
    }

    /// Learn from one update's experience: gradients, clipping, optimizer step(s); with the
    /// episodes the algorithm collected itself, if it did. `rng` is the training stream (PPO
    /// draws its minibatch shuffles from it, MAML its tasks' streams; REINFORCE draws nothing).
    pub fn update(
        &mut self,
        learner: &mut Learner,
        experience: Experience,
        cfg: &crate::config::TrainConfig,
        update: usize,
        rng: &mut Rng,
    ) -> Result<(UpdateStats, Option<maml::Collected>)> {
        match (self, experience) {
            (Algorithm::Maml(m), Experience::Tasks(variants)) => m
                .meta_update(learner, variants, cfg, update, rng)
                .map(|(stats, collected)| (stats, Some(collected))),
            (Algorithm::Maml(_), Experience::Batch { .. }) | (_, Experience::Tasks(_)) => Err(
                Error::Internal("an algorithm given the other kind of experience".into()),
            ),
            (algorithm, Experience::Batch { batch, episodes }) => {
                let stats = match algorithm {
                    Algorithm::Reinforce(r) => r.update(learner, batch, episodes, cfg, update)?,
                    Algorithm::Ppo(p) => p.update(learner, batch, episodes, cfg, update, rng)?,
                    Algorithm::Sac(s) => s.update(learner, batch, episodes.variant, update, rng)?,
                    Algorithm::Maml(_) => unreachable!("matched above"),
                };
                Ok((stats, None))
            }
        }
    }
}

/// Per-episode facts the trainer knows and the agent does not (used only by losses).
#[derive(Debug, Clone, Copy)]
pub struct EpisodeInfo<'a> {
    /// Training-variant index of each episode of the batch.
    pub variant: &'a [usize],
    /// Number of training variants.
    pub variants: usize,
    /// Standardised hidden parameters of each episode (as drawn, under domain randomisation),
    /// `(B, k)`.
    pub hidden: &'a crate::nn::Mat,
}

/// The context objectives on the batch's contexts (and a posterior's `μ, σ`), then the
/// encoder's backward from everything that reached `grad.dz` — the policy's share, if any, and
/// the objectives'; returns the objectives' loss. REINFORCE and PPO differ only before this.
#[allow(clippy::too_many_arguments)]
pub(crate) fn objectives_and_encoder_backward(
    agent: &mut Agent,
    objectives: &mut [Box<dyn ContextObjective>],
    cache: &mut crate::agent::EncoderCache,
    grad: &mut ContextGrad,
    z: &crate::nn::Mat,
    features: &crate::nn::Mat,
    probes: &crate::nn::Mat,
    episodes: &EpisodeInfo,
) -> f64 {
    let posterior = agent.posterior(cache);
    let context = ContextBatch {
        z,
        variant: episodes.variant,
        hidden: episodes.hidden,
        probes,
        posterior: posterior.map(|(mu, sigma)| Posterior { mu, sigma }),
    };
    grad.clear_posterior(&context);
    let mut loss = 0.0;
    for o in objectives.iter_mut() {
        loss += o.loss_and_backward(&context, grad);
    }
    // A context-free baseline's z is constant 0: it has no encoder to train.
    if let Some(encoder) = agent.encoder_mut() {
        encoder.backward(features, cache, &grad.dz, grad.posterior());
    }
    loss
}
