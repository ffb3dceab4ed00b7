//! PPO on encoder, policy and a value head, top to bottom (CleanRL's order):
//! 1. **Values.** The value head `V(s, z)` (an MLP on the policy's input row
//!    `[state / OBS_SCALE, z]`) on every row of the batch and on each episode's last
//!    next-state `s_T`, before any step of this update.
//! 2. **Advantages.** GAE(λ) with γ = `train.gamma`: `δ_t = r_t + γ V(s_{t+1}) − V(s_t)`,
//!    `A_t = δ_t + γλ A_{t+1}`; after a *terminated* step `V(s_{t+1}) = 0`, after a
//!    *truncated* one (the time limit) `V(s_T)`: the state still has a future. Value targets
//!    `R_t = A_t + V(s_t)`. The advantages are then normalised once for the whole batch.
//! 3. **Loss**, per minibatch of `B` whole episodes, each term summed over an episode's steps
//!    and averaged over the episodes (REINFORCE's scale, so `train.entropy_coef` and the
//!    objectives' weights mean the same under both algorithms):
//!    `L = −(1/B) Σ min(ρ_t A_t, clip(ρ_t, 1 − ε, 1 + ε) A_t) + c_v · ½ (1/B) Σ (V − R)²
//!    − β (1/B) Σ H + Σ objectives`, `ρ_t = π(a_t|s_t, z) / π_old(a_t|s_t, z)` from the log-probs
//!    the rollout stored. `z` is recomputed from the minibatch's probes inside the loss, so the
//!    surrogate's gradient reaches the encoder (as REINFORCE's does); the value loss's reaches
//!    it only with `train.value_trains_encoder` (otherwise `z` is a constant input of the value
//!    head). [`ppo_loss_and_backward`] is the one gradient-checked loss path.
//! 4. **Update.** `ppo_epochs` passes, each over `minibatches` minibatches of the episodes
//!    shuffled from the training stream; after each minibatch, agent (with objectives) and value
//!    head are each clipped to `grad_clip` and stepped by their own Adam.

use rand::seq::SliceRandom;

use super::reinforce::advantage_options;
use super::{EpisodeInfo, Learner, LossStats, UpdateStats};
use crate::agent::{Agent, AgentCache};
use crate::config::TrainConfig;
use crate::data::returns::{advantages, gae, Baseline, Ends, Scratch};
use crate::data::Buffer;
use crate::error::{Error, Result};
use crate::nn::{clipped_surrogate_loss, gaussian_clipped_surrogate_loss, Mat, Mlp, MlpCache};
use crate::objectives::{ContextGrad, ContextObjective};
use crate::rng::Rng;
use crate::rollout::EpisodeBatch;

/// Scratch buffers of one PPO learner.
#[derive(Debug, Clone, Default)]
pub struct Ppo {
    /// `V(s_t, z)` per row, before the update.
    values: Vec<f64>,
    /// `V(s_T, z)` per episode, at its last next-state.
    bootstrap: Vec<f64>,
    next: Vec<f64>,
    running: Vec<f64>,
    gae: Vec<f64>,
    targets: Vec<f64>,
    /// Normalised advantages per row.
    advantages: Vec<f64>,
    groups: Vec<usize>,
    scratch: Scratch,
    final_inputs: Mat,
    value_cache: MlpCache,
    /// The episodes in the order of this pass.
    order: Vec<usize>,
    /// Each episode's index in the current minibatch (`usize::MAX`: not in it).
    local: Vec<usize>,
    mb: Minibatch,
    ws: PpoWorkspace,
}

/// The rows and episodes of one minibatch, gathered from the batch in its time-major order.
#[derive(Debug, Clone, Default)]
struct Minibatch {
    buffer: Buffer,
    advantages: Vec<f64>,
    targets: Vec<f64>,
    features: Mat,
    probes: Mat,
    noise: Mat,
    hidden: Mat,
    variant: Vec<usize>,
}

impl Minibatch {
    /// Episodes `chunk` of `batch` (their rows keep the batch's order; episode `chunk[j]`
    /// becomes episode `j`). Allocates only while its buffers grow.
    fn gather(
        &mut self,
        batch: &EpisodeBatch,
        episodes: &EpisodeInfo,
        chunk: &[usize],
        (advantages, targets): (&[f64], &[f64]),
        local: &mut Vec<usize>,
    ) {
        local.clear();
        local.resize(batch.len(), usize::MAX);
        for (j, &e) in chunk.iter().enumerate() {
            local[e] = j;
        }
        let m = chunk.len();
        let noise = batch.noise();
        self.features.set_shape(m, batch.features.cols());
        self.probes.set_shape(m, batch.probe_features.cols());
        self.noise
            .set_shape(noise.map_or(0, |_| m), batch.noise.cols());
        self.hidden.set_shape(m, episodes.hidden.cols());
        self.variant.clear();
        for (j, &e) in chunk.iter().enumerate() {
            self.features
                .row_mut(j)
                .copy_from_slice(batch.features.row(e));
            self.probes
                .row_mut(j)
                .copy_from_slice(batch.probe_features.row(e));
            if let Some(noise) = noise {
                self.noise.row_mut(j).copy_from_slice(noise.row(e));
            }
            self.hidden
                .row_mut(j)
                .copy_from_slice(episodes.hidden.row(e));
            self.variant.push(episodes.variant[e]);
        }
        let buf = &batch.buffer;
        self.buffer.clear(buf.inputs.cols(), buf.action_dim);
        self.advantages.clear();
        self.targets.clear();
        for r in 0..buf.len() {
            let j = local[buf.episode[r]];
            if j == usize::MAX {
                continue;
            }
            let row = self.buffer.inputs.rows();
            self.buffer.inputs.set_rows(row + 1);
            self.buffer
                .inputs
                .row_mut(row)
                .copy_from_slice(buf.inputs.row(r));
            self.buffer.push(
                j,
                buf.timestep[r],
                buf.act(r),
                buf.log_probs[r],
                buf.rewards[r],
                buf.terminated[r],
                buf.truncated[r],
            );
            self.advantages.push(advantages[r]);
            self.targets.push(targets[r]);
        }
    }
}

impl Ppo {
    /// One update from a collected batch (see the module docs).
    pub fn update(
        &mut self,
        learner: &mut Learner,
        batch: &mut EpisodeBatch,
        episodes: &EpisodeInfo,
        cfg: &TrainConfig,
        update: usize,
        rng: &mut Rng,
    ) -> Result<UpdateStats> {
        let b = batch.len();
        let critic = learner
            .critic
            .as_mut()
            .ok_or_else(|| Error::Internal("PPO without a value head".into()))?;
        // 1. Values of every row and of every episode's last next-state, before any step.
        let buf = &batch.buffer;
        let v = critic.net.forward(buf.inputs.view(), &mut self.value_cache);
        self.values.clear();
        self.values.extend_from_slice(v.as_slice());
        let policy = &learner.agent.policy();
        self.final_inputs
            .set_shape(b, policy.obs_dim() + learner.agent.latent_dim());
        for (e, obs) in batch.final_obs().iter().enumerate() {
            policy.write_input(obs, batch.z.row(e), self.final_inputs.row_mut(e));
        }
        let v = critic
            .net
            .forward(self.final_inputs.view(), &mut self.value_cache);
        self.bootstrap.clear();
        self.bootstrap.extend_from_slice(v.as_slice());

        // 2. GAE(λ) advantages and value targets.
        let ends = Ends {
            terminated: &buf.terminated,
            truncated: &buf.truncated,
            bootstrap: &self.bootstrap,
        };
        gae(
            &buf.rewards,
            &buf.episode,
            &self.values,
            ends,
            b,
            cfg.gamma,
            cfg.gae_lambda,
            &mut self.next,
            &mut self.running,
            &mut self.gae,
            &mut self.targets,
        );
        // Normalised once over the whole batch, not per minibatch: a minibatch here is one to
        // a few whole episodes (6 episodes in 4 minibatches is 1–2 each), whose mean and spread
        // would be mostly noise, and a single episode's advantages would be forced to mean 0
        // though the whole episode may have gone better than expected. The batch statistics go
        // through REINFORCE's `AdvantageOptions`, so `normalize_per_variant` (each variant over
        // its own rows — a failing variant's advantages are not swamped by a solved one's) and
        // `equal_variant_weight` mean what they mean there. The value function is the
        // baseline: REINFORCE's per-timestep baseline is not subtracted.
        self.groups.clear();
        self.groups
            .extend(buf.episode.iter().map(|&e| episodes.variant[e]));
        let opts = crate::data::returns::AdvantageOptions {
            baseline: Baseline::None,
            baseline_per_variant: false,
            baseline_loo: false,
            ..advantage_options(cfg)
        };
        advantages(
            &self.gae,
            &buf.timestep,
            &self.groups,
            episodes.variants.max(1),
            opts,
            &mut self.scratch,
            &mut self.advantages,
        );

        // 3–4. Epochs of shuffled minibatches of whole episodes.
        let m = cfg.minibatches.min(b).max(1);
        self.order.clear();
        self.order.extend(0..b);
        let mut sum = LossStats::default();
        let mut grad_norm = 0.0;
        let mut steps = 0;
        for _ in 0..cfg.ppo_epochs {
            self.order.shuffle(rng);
            for k in 0..m {
                let chunk = minibatch(&self.order, k, m);
                self.mb.gather(
                    batch,
                    episodes,
                    chunk,
                    (&self.advantages, &self.targets),
                    &mut self.local,
                );
                learner.zero_grad();
                let info = EpisodeInfo {
                    variant: &self.mb.variant,
                    variants: episodes.variants,
                    hidden: &self.mb.hidden,
                };
                let pb = PpoBatch {
                    features: &self.mb.features,
                    probes: &self.mb.probes,
                    noise: (self.mb.noise.rows() > 0).then_some(&self.mb.noise),
                    advantages: &self.mb.advantages,
                    targets: &self.mb.targets,
                    clip: cfg.clip,
                    entropy_coef: cfg.entropy_coef,
                    value_coef: cfg.value_coef,
                    pg_to_encoder: cfg.policy_gradient_to_encoder,
                    value_to_encoder: cfg.value_trains_encoder,
                    episodes: &info,
                };
                let critic = learner.critic.as_mut().expect("checked above");
                let loss = ppo_loss_and_backward(
                    learner.agent,
                    critic.net,
                    &mut self.mb.buffer,
                    &pb,
                    learner.objectives,
                    &mut self.ws,
                );
                if !loss.loss.is_finite() {
                    return Err(Error::Diverged(format!(
                        "update {update}: the PPO loss is {}",
                        loss.loss
                    )));
                }
                grad_norm += learner.step(cfg.grad_clip, update)?;
                steps += 1;
                sum.loss += loss.loss;
                sum.policy_loss += loss.policy_loss;
                sum.objective_loss += loss.objective_loss;
                sum.value_loss += loss.value_loss;
                sum.entropy += loss.entropy;
            }
        }
        let k = steps.max(1) as f64;
        let mean = LossStats {
            loss: sum.loss / k,
            policy_loss: sum.policy_loss / k,
            objective_loss: sum.objective_loss / k,
            entropy: sum.entropy / k,
            probe_loss: 0.0,
            value_loss: sum.value_loss / k,
        };
        Ok(UpdateStats {
            loss: mean,
            grad_norm: grad_norm / k,
        })
    }
}

/// Minibatch `k` of `m` over the shuffled episode `order`: the `k`-th of `m` consecutive
/// slices, sizes within one of each other, together every episode once.
fn minibatch(order: &[usize], k: usize, m: usize) -> &[usize] {
    let b = order.len();
    &order[k * b / m..(k + 1) * b / m]
}

/// Buffers for [`ppo_loss_and_backward`].
#[derive(Debug, Clone, Default)]
pub struct PpoWorkspace {
    pub cache: AgentCache,
    value_cache: MlpCache,
    z: Mat,
    weights: Vec<f64>,
    log_probs: Mat,
    dlogits: Mat,
    dinputs: Mat,
    dvalues: Mat,
    dvinputs: Mat,
    grad: ContextGrad,
}

/// The fixed inputs of PPO's loss on one minibatch.
#[derive(Debug, Clone, Copy)]
pub struct PpoBatch<'a> {
    /// `(B, input_width)` encoder inputs of the minibatch's episodes.
    pub features: &'a Mat,
    /// `(B, probe_steps · per_step)` their probes in [`crate::data::RECORD_LAYOUT`] (for the
    /// context objectives).
    pub probes: &'a Mat,
    /// `(B, latent_dim)` a probabilistic encoder's ε, the rollout's (`None`: deterministic).
    pub noise: Option<&'a Mat>,
    /// Normalised advantage `A_t` per row of the buffer.
    pub advantages: &'a [f64],
    /// Value target `R_t` per row.
    pub targets: &'a [f64],
    /// `ε` of the ratio's clip.
    pub clip: f64,
    /// `β`, per step of an episode (summed over its steps, averaged over the episodes).
    pub entropy_coef: f64,
    /// `c_v`.
    pub value_coef: f64,
    /// Whether the surrogate's gradient reaches the encoder through `z`.
    pub pg_to_encoder: bool,
    /// Whether the value loss's gradient reaches the encoder through `z`.
    pub value_to_encoder: bool,
    pub episodes: &'a EpisodeInfo<'a>,
}

/// PPO's loss on one minibatch (module docs, step 3), with gradients *accumulated* into
/// `agent`, `value` and the objectives. A function of the parameters alone: probes, states,
/// actions, old log-probs, advantages and targets are fixed; `z` is recomputed from the probes
/// (a probabilistic encoder's with the rollout's noise).
pub fn ppo_loss_and_backward(
    agent: &mut Agent,
    value: &mut Mlp,
    buffer: &mut Buffer,
    batch: &PpoBatch,
    objectives: &mut [Box<dyn ContextObjective>],
    ws: &mut PpoWorkspace,
) -> LossStats {
    let num_episodes = batch.features.rows();
    let latent = agent.latent_dim();
    let n = buffer.len();
    // Every term is a sum over each episode's steps, averaged over the episodes.
    let per_episode = 1.0 / num_episodes.max(1) as f64;
    // Forward: z = encoder(probe features, ε), into every row's policy (and value) input.
    let z = agent.encode(batch.features, batch.noise, &mut ws.cache.encoder);
    ws.z.copy_from(z);
    let obs_dim = agent.kind().obs_dim();
    for r in 0..n {
        let ep = buffer.episode[r];
        buffer.inputs.row_mut(r)[obs_dim..].copy_from_slice(ws.z.row(ep));
    }
    // The clipped surrogate and the entropy bonus.
    ws.weights.clear();
    ws.weights
        .extend(batch.advantages.iter().map(|a| a * per_episode));
    let out = agent
        .policy()
        .forward(buffer.inputs.view(), &mut ws.cache.policy);
    let beta = batch.entropy_coef * per_episode;
    let surrogate = match agent.policy().log_std() {
        None => clipped_surrogate_loss(
            out,
            &buffer.actions,
            &buffer.log_probs,
            &ws.weights,
            batch.clip,
            beta,
            &mut ws.log_probs,
            &mut ws.dlogits,
        ),
        // The Gaussian head: `out` is the mean; the log-std's gradient goes to its own bias.
        Some(log_std) => {
            let (s, dlog_std) = gaussian_clipped_surrogate_loss(
                out,
                log_std,
                &buffer.values,
                &buffer.log_probs,
                &ws.weights,
                batch.clip,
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
            s
        }
    };
    agent.policy_mut().backward(
        &buffer.inputs,
        &mut ws.cache.policy,
        &ws.dlogits,
        &mut ws.dinputs,
    );
    // z[e] feeds every row of episode e: dL/dz[e] = Σ_{rows of e} dL/dinput[row, 4..].
    let dz = &mut ws.grad.dz;
    dz.set_shape(num_episodes, latent);
    dz.fill(0.0);
    if batch.pg_to_encoder {
        add_z_columns(dz, &ws.dinputs, &buffer.episode);
    }
    // The value loss c_v · ½ (1/B) Σ (V − R)², so dL/dV_t = c_v (V_t − R_t) / B.
    let v = value.forward(buffer.inputs.view(), &mut ws.value_cache);
    ws.dvalues.set_shape(n, 1);
    let mut sq = 0.0;
    for r in 0..n {
        let d = v.get(r, 0) - batch.targets[r];
        sq += d * d;
        ws.dvalues.row_mut(r)[0] = batch.value_coef * d * per_episode;
    }
    let value_loss = batch.value_coef * 0.5 * sq * per_episode;
    if batch.value_to_encoder {
        value.backward(
            buffer.inputs.view(),
            &mut ws.value_cache,
            &ws.dvalues,
            Some(&mut ws.dvinputs),
        );
        add_z_columns(&mut ws.grad.dz, &ws.dvinputs, &buffer.episode);
    } else {
        value.backward(buffer.inputs.view(), &mut ws.value_cache, &ws.dvalues, None);
    }
    let objective_loss = super::objectives_and_encoder_backward(
        agent,
        objectives,
        &mut ws.cache.encoder,
        &mut ws.grad,
        &ws.z,
        batch.features,
        batch.probes,
        batch.episodes,
    );
    LossStats {
        loss: surrogate.loss + value_loss + objective_loss,
        policy_loss: surrogate.loss,
        objective_loss,
        // The mean entropy per step, as REINFORCE reports it.
        entropy: surrogate.entropy_sum / n.max(1) as f64,
        probe_loss: 0.0,
        value_loss,
    }
}

/// `dz[episode[r]] += d[r, d..]` for every row: the z columns (the last `latent_dim`) of an
/// input gradient, summed per episode.
fn add_z_columns(dz: &mut Mat, d: &Mat, episode: &[usize]) {
    let obs_dim = d.cols() - dz.cols();
    for (r, &ep) in episode.iter().enumerate() {
        for (t, s) in dz.row_mut(ep).iter_mut().zip(&d.row(r)[obs_dim..]) {
            *t += s;
        }
    }
}

#[cfg(test)]
mod tests;
