//! REINFORCE on encoder and policy jointly, top to bottom (CleanRL style):
//! 1. **Returns.** Discounted returns-to-go `G_t`, minus a baseline (per-timestep batch mean by
//!    default), normalised over the batch: advantages `A_t`; weights `A_t / B`.
//! 2. **Loss.** `L = −(1/B) Σ_episodes Σ_t A_t log π(a_t|s_t, z) − β·(1/B) Σ H + Σ objectives`,
//!    plus for a learned probe policy `−(λ/B) Σ_e A_{e,0} Σ_k log π_probe(a_k|x_k) − β_p·(1/B) Σ H`.
//!    `z` is recomputed from the probes *inside* the loss, so its gradient flows into the
//!    encoder; [`loss_and_backward`] is the one gradient-checked loss path.
//! 3. **Update.** Global-norm clipping, Adam.

use super::{EpisodeInfo, Learner, UpdateStats};
use crate::agent::{Agent, AgentCache, PolicyTape};
use crate::config::TrainConfig;
use crate::data::returns::{advantages, returns_to_go, AdvantageOptions, Scratch};
use crate::data::Buffer;
use crate::error::{Error, Result};
use crate::nn::{gaussian_policy_gradient_loss, policy_gradient_loss, Mat};
use crate::objectives::{ContextGrad, ContextObjective};
use crate::rollout::EpisodeBatch;

/// Scratch buffers of one REINFORCE learner.
#[derive(Debug, Clone, Default)]
pub struct Reinforce {
    running: Vec<f64>,
    rtg: Vec<f64>,
    weights: Vec<f64>,
    /// Training variant of each row.
    groups: Vec<usize>,
    scratch: Scratch,
    ws: LossWorkspace,
}

impl Reinforce {
    /// One update from a collected batch (see the module docs).
    pub fn update(
        &mut self,
        learner: &mut Learner,
        batch: &mut EpisodeBatch,
        episodes: &EpisodeInfo,
        cfg: &TrainConfig,
        update: usize,
    ) -> Result<UpdateStats> {
        let b = batch.len();
        // 1. Returns-to-go and advantages; the weights carry the 1/B of the batch mean.
        let buf = &batch.buffer;
        returns_to_go(
            &buf.rewards,
            &buf.episode,
            b,
            cfg.gamma,
            &mut self.running,
            &mut self.rtg,
        );
        self.groups.clear();
        self.groups
            .extend(buf.episode.iter().map(|&e| episodes.variant[e]));
        let groups = episodes.variants.max(1);
        advantages(
            &self.rtg,
            &buf.timestep,
            &self.groups,
            groups,
            advantage_options(cfg),
            &mut self.scratch,
            &mut self.weights,
        );
        self.weights.iter_mut().for_each(|a| *a /= b as f64);

        // 2. Loss and gradients through policy and encoder, on the rollout's activations.
        std::mem::swap(&mut self.ws.tape, &mut batch.tape);
        learner.zero_grad();
        let pg = PgBatch {
            features: &batch.features,
            probes: &batch.probe_features,
            // (The field, not `batch.noise()`: the buffer is borrowed mutably below.)
            noise: (batch.noise.rows() > 0).then_some(&batch.noise),
            weights: &self.weights,
            entropy_coef: cfg.entropy_coef,
            pg_to_encoder: cfg.policy_gradient_to_encoder,
            probe_weight: cfg.probe_weight,
            probe_entropy: cfg.probe_entropy,
            episodes,
        };
        let loss = loss_and_backward(
            learner.agent,
            &mut batch.buffer,
            &pg,
            learner.objectives,
            &mut self.ws,
        );
        if !loss.loss.is_finite() {
            return Err(Error::Diverged(format!(
                "update {update}: the loss is {}",
                loss.loss
            )));
        }

        // 3. Clip and step.
        let grad_norm = learner.step(cfg.grad_clip, update)?;
        Ok(UpdateStats { loss, grad_norm })
    }
}

/// The advantage settings of a config.
pub fn advantage_options(cfg: &TrainConfig) -> AdvantageOptions {
    AdvantageOptions {
        baseline: cfg.baseline,
        baseline_per_variant: cfg.baseline_per_variant,
        baseline_loo: cfg.baseline_loo,
        normalize: cfg.normalize_advantages,
        normalize_per_variant: cfg.normalize_per_variant,
        equal_variant_weight: cfg.equal_variant_weight,
    }
}

/// Buffers for [`loss_and_backward`].
#[derive(Debug, Clone, Default)]
pub struct LossWorkspace {
    pub cache: AgentCache,
    /// A rollout's policy activations ([`PolicyTape`]): the loss uses them when they are
    /// exactly its forward pass's, and otherwise computes that pass.
    pub tape: PolicyTape,
    /// Whether the last loss used `tape`.
    pub used_tape: bool,
    z: Mat,
    log_probs: Mat,
    dlogits: Mat,
    dinputs: Mat,
    grad: ContextGrad,
    probe_weights: Vec<f64>,
}

/// The fixed inputs of the loss: probes, per-row weights and the episodes' facts.
#[derive(Debug, Clone, Copy)]
pub struct PgBatch<'a> {
    /// `(B, input_width)` encoder inputs.
    pub features: &'a Mat,
    /// `(B, probe_steps · per_step)` the probes in [`crate::data::RECORD_LAYOUT`] (for the
    /// context objectives and the learned probe policy).
    pub probes: &'a Mat,
    /// `(B, latent_dim)` a probabilistic encoder's ε, the rollout's (`None`: deterministic).
    pub noise: Option<&'a Mat>,
    /// `A_t / B` per row of the buffer.
    pub weights: &'a [f64],
    pub entropy_coef: f64,
    /// Whether the policy term's gradient reaches the encoder through `z`.
    pub pg_to_encoder: bool,
    /// Weight `λ` of a learned probe policy's REINFORCE term (`train.probe_weight`).
    pub probe_weight: f64,
    /// Its entropy bonus `β_p` (`train.probe_entropy`).
    pub probe_entropy: f64,
    pub episodes: &'a EpisodeInfo<'a>,
}

/// What one loss evaluation measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossStats {
    pub loss: f64,
    pub policy_loss: f64,
    /// Sum of the context objectives' losses.
    pub objective_loss: f64,
    /// Mean policy entropy per step.
    pub entropy: f64,
    /// The learned probe policy's term (0 without one).
    pub probe_loss: f64,
    /// PPO's weighted value loss `c_v · ½ mean (V − R)²` (0 for REINFORCE).
    pub value_loss: f64,
}

/// The full training loss of one batch, with gradients *accumulated* into `agent` and the
/// objectives. The loss is a function of the parameters alone: probes, states, actions and
/// weights are fixed; `z` is recomputed from the probes here (a probabilistic encoder's with
/// the rollout's noise, so the loss is the same deterministic function of the parameters).
pub fn loss_and_backward(
    agent: &mut Agent,
    buffer: &mut Buffer,
    batch: &PgBatch,
    objectives: &mut [Box<dyn ContextObjective>],
    ws: &mut LossWorkspace,
) -> LossStats {
    let num_episodes = batch.features.rows();
    if let Some(net) = agent.rl2_mut() {
        // RL²: the same loss through its GRU, over probe and episode (agent/rl2.rs).
        let beta = batch.entropy_coef / num_episodes as f64;
        let pg = net.loss_and_backward(
            batch.features,
            buffer,
            batch.weights,
            beta,
            &mut ws.cache.rl2,
        );
        let n = buffer.len().max(1) as f64;
        return LossStats {
            loss: pg.loss,
            policy_loss: pg.loss,
            entropy: pg.entropy_sum / n,
            ..LossStats::default()
        };
    }
    let latent = agent.latent_dim();
    let obs_dim = agent.kind().obs_dim();
    let n = buffer.len();
    // Forward: z = encoder(probe features, ε) (FLAP: the episode's variant's output layer),
    // then policy on concat(state, z[episode]).
    match agent.flap() {
        Some(flap) => flap.write_heads(batch.episodes.variant, &mut ws.z),
        None => {
            let z = agent.encode(batch.features, batch.noise, &mut ws.cache.encoder);
            ws.z.copy_from(z);
        }
    }
    for r in 0..n {
        let ep = buffer.episode[r];
        buffer.inputs.row_mut(r)[obs_dim..].copy_from_slice(ws.z.row(ep));
    }
    // The rollout computed this pass already when the tape matches (same parameters, same
    // inputs — z above included): the same bits (tested), without recomputing them.
    let policy_cache = match ws.tape.activations(agent.policy(), &buffer.inputs) {
        Some(recorded) => {
            ws.used_tape = true;
            recorded
        }
        None => {
            ws.used_tape = false;
            agent
                .policy()
                .forward(buffer.inputs.view(), &mut ws.cache.policy);
            &mut ws.cache.policy
        }
    };
    let out = agent.policy().logits(policy_cache);
    // The entropy bonus is averaged per episode like the policy term: β/B per step.
    let beta = batch.entropy_coef / num_episodes as f64;
    let pg = match agent.policy().log_std() {
        None => policy_gradient_loss(
            out,
            &buffer.actions,
            batch.weights,
            beta,
            &mut ws.log_probs,
            &mut ws.dlogits,
        ),
        // The Gaussian head: `out` is the mean; the log-std's gradient goes to its own bias.
        Some(log_std) => {
            let (pg, dlog_std) = gaussian_policy_gradient_loss(
                out,
                log_std,
                &buffer.values,
                batch.weights,
                beta,
                &mut ws.dlogits,
            );
            let head = agent
                .policy_mut()
                .log_std
                .as_mut()
                .expect("a Gaussian head");
            for (db, g) in head.layers[0].db.iter_mut().zip(dlog_std) {
                *db += g;
            }
            pg
        }
    };
    // Backward through the policy, into its inputs.
    agent
        .policy_mut()
        .backward(&buffer.inputs, policy_cache, &ws.dlogits, &mut ws.dinputs);
    // z[e] feeds every step of episode e: dL/dz[e] = Σ_{rows of e} dL/dinput[row, d..].
    let dz = &mut ws.grad.dz;
    dz.set_shape(num_episodes, latent);
    dz.fill(0.0);
    for r in 0..n {
        let ep = buffer.episode[r];
        let src = &ws.dinputs.row(r)[obs_dim..];
        for (d, s) in dz.row_mut(ep).iter_mut().zip(src) {
            *d += s;
        }
    }
    if !batch.pg_to_encoder {
        // Stop the policy gradient at z: only the context objectives train the encoder.
        dz.fill(0.0);
    }
    let objective_loss = match agent.flap_mut() {
        // The policy gradient reaches the variants' layers, not the adapter (its own loss).
        Some(flap) => {
            flap.heads_backward(batch.episodes.variant, dz);
            0.0
        }
        None => super::objectives_and_encoder_backward(
            agent,
            objectives,
            &mut ws.cache.encoder,
            &mut ws.grad,
            &ws.z,
            batch.features,
            batch.probes,
            batch.episodes,
        ),
    };
    // The learned probe policy. Its actions come before the episode, so their return-to-go is
    // the episode's whole return G_0: each probe action is weighted by the advantage of the
    // episode's first step (`weights` = A_{e,0}/B, the same baseline, normalisation and
    // variant weighting as the policy's), which puts the probe on the policy's scale —
    // probe_weight 1 counts the probe like one more step of its episode.
    let mut probe_loss = 0.0;
    if let Some(probe) = agent.probe_net_mut() {
        ws.probe_weights.clear();
        ws.probe_weights.resize(num_episodes, 0.0);
        for r in (0..n).filter(|&r| buffer.timestep[r] == 0) {
            ws.probe_weights[buffer.episode[r]] = batch.probe_weight * batch.weights[r];
        }
        probe_loss = probe.loss_and_backward(
            batch.probes,
            &ws.probe_weights,
            batch.probe_entropy,
            &mut ws.cache.probe,
        );
    }
    LossStats {
        loss: pg.loss + objective_loss + probe_loss,
        policy_loss: pg.loss,
        objective_loss,
        probe_loss,
        value_loss: 0.0,
        entropy: if n > 0 {
            pg.entropy_sum / n as f64
        } else {
            0.0
        },
    }
}

#[cfg(test)]
mod tape_tests;
#[cfg(test)]
mod tests;
