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
        self.buffer.clear(buf.inputs.cols());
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
        let policy = &learner.agent.policy;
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
                let chunk = &self.order[k * b / m..(k + 1) * b / m];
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
    /// `(B, probe_steps · 9)` their probes in the plain layout (for context objectives).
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
    let obs_dim = agent.policy.obs_dim();
    for r in 0..n {
        let ep = buffer.episode[r];
        buffer.inputs.row_mut(r)[obs_dim..].copy_from_slice(ws.z.row(ep));
    }
    // The clipped surrogate and the entropy bonus.
    ws.weights.clear();
    ws.weights
        .extend(batch.advantages.iter().map(|a| a * per_episode));
    let out = agent
        .policy
        .forward(buffer.inputs.view(), &mut ws.cache.policy);
    let beta = batch.entropy_coef * per_episode;
    let surrogate = match agent.policy.log_std() {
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
                log_std[0],
                &buffer.values,
                &buffer.log_probs,
                &ws.weights,
                batch.clip,
                beta,
                &mut ws.dlogits,
            );
            let head = agent.policy.log_std.as_mut().expect("a Gaussian head");
            head.layers[0].db[0] += dlog_std;
            s
        }
    };
    agent.policy.backward(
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
mod tests {
    use super::*;
    use crate::agent::OBS_DIM;
    use crate::algo::Algorithm;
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

    /// A real batch with old log-probs moved off the current policy's so the ratios
    /// `ρ = exp(offset)` are 1, e^{±0.1} (inside the clip of 0.2) or e^{±0.5} (outside, on
    /// either side): far from the kinks at 1 ± ε, where the loss has no derivative.
    fn batch_off_policy(t: &mut Trainer) -> (Buffer, Vec<f64>, Vec<f64>) {
        t.update().unwrap();
        let mut buffer = t.batch.buffer.clone();
        let n = buffer.len();
        assert!(n > 10);
        // The current encoder's z (the update changed it since the rollout), as in the loss.
        let mut cache = t.agent.new_cache();
        let z = t
            .agent
            .encode(&t.batch.features, t.batch.noise(), &mut cache.encoder);
        let d = t.agent.policy.obs_dim();
        for r in 0..n {
            buffer.inputs.row_mut(r)[d..].copy_from_slice(z.row(buffer.episode[r]));
        }
        let logits = t
            .agent
            .policy
            .forward(buffer.inputs.view(), &mut cache.policy);
        let mut lp = Mat::default();
        log_softmax(logits, &mut lp);
        let offsets = [0.0, 0.1, -0.1, 0.5, -0.5];
        for r in 0..n {
            let current = match t.agent.policy.log_std() {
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
        let encoder = agent.encoder.num_params();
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
            let mut config = Config::from_json(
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
            .unwrap();
            config.name = "test".into();
            edit(&mut config);
            config.validate().unwrap();
            eprintln!("case: {name}");
            check_ppo_loss(config);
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
        t.update().unwrap();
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
            t.agent.policy.write_input(obs, z, &mut input);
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
            (agent.encoder.flat_grads(), value.flat_grads())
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
}
