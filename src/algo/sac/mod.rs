//! Soft actor-critic (Haarnoja et al. 2018; for discrete actions Christodoulou 2019), off-policy,
//! in the trainer's loop: each update's episodes (collected by the agent's policy, sampling)
//! go into a replay buffer, then `updates_per_step` gradient steps per environment step of the
//! episodes proper are taken, each on `batch_size` transitions drawn uniformly:
//! 1. **Contexts.** `z = encoder(input of each transition's episode)` (zero for the
//!    context-free baseline), kept for the step; a PEARL encoder's `z` is a sample of its
//!    posterior, `μ + σ ε` with `ε` drawn per transition (reparameterised, as published).
//!    The input is the episode's probe, or with `train.sac.context = "recent"` (PEARL's
//!    per-task encoder buffer) `context_size` transitions drawn from the most recent of the
//!    episode's task, probes' and episodes' alike ([`TaskContexts`]).
//! 2. **Targets** ([`loss::soft_targets`]): the target critics and the policy at `s′`, no
//!    gradient; termination masks the future, truncation does not.
//! 3. **Critics** ([`loss::critic_loss_and_backward`]): both critics' squared Bellman errors;
//!    their gradient reaches the encoder through `z` — the encoder is trained by the critics'
//!    loss, as PEARL's is, plus for PEARL `train.kl_weight` × the posteriors' KL from
//!    `N(0, I)` averaged over the step's contexts ([`context_backward`]) — and critics
//!    and encoder take one Adam step each (`train.sac.critic_learning_rate`).
//! 4. **Actor** ([`loss::actor_loss_and_backward`]) on the same transitions with `z` held
//!    fixed (detached, as PEARL's actor sees it): one Adam step of the policy
//!    (`train.learning_rate`).
//! 5. **Temperature**: one Adam step of `log α` towards `target_entropy`.
//! 6. **Targets' Polyak step** `θ̄ ← τ θ + (1 − τ) θ̄`.
//!
//! No step clips gradients (SAC's practice); a NaN or infinity still stops training. Every
//! random draw (the transitions, the recent contexts' transitions, the actor's and the
//! target's `ε`) comes from the training stream. The replay buffer, the tasks' recent
//! transitions, critics and temperature are not stored in a checkpoint: `--resume`
//! of an interrupted SAC run trains the seed again from the beginning, which, training being
//! deterministic, ends with the bits of an uninterrupted run.

pub mod loss;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_pearl;

use rand_distr::{Distribution, StandardNormal};

use super::{clip_and_step, Learner, LossStats, UpdateStats};
use crate::agent::posterior::kl_to_standard_normal;
use crate::agent::{Agent, Encoder, EncoderCache};
use crate::config::SacContext;
use crate::config::{Config, SacConfig};
use crate::data::probe::Scales;
use crate::data::replay::{Replay, ReplayBatch, Step};
use crate::data::task_context::TaskContexts;
use crate::error::Result;
use crate::nn::{Adam, Mat, Mlp, Params};
use crate::rng::{init_stream, Rng};
use crate::rollout::EpisodeBatch;
use loss::{ActionInput, LossWorkspace, Transitions};

/// The temperature's one parameter, `log α`, with its gradient.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogAlpha {
    value: [f64; 1],
    grad: [f64; 1],
}

impl LogAlpha {
    pub fn alpha(&self) -> f64 {
        self.value[0].exp()
    }
}

impl Params for LogAlpha {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        f(&mut self.value, &mut self.grad);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        f(&self.value, &self.grad);
    }
}

/// PEARL's per-task contexts: the tasks' rings and the transitions a context draws.
#[derive(Debug, Clone)]
struct RecentContexts {
    rings: TaskContexts,
    size: usize,
}

/// SAC's networks, optimizers, replay buffer and scratch.
#[derive(Debug, Clone)]
pub struct Sac {
    pub critics: [Mlp; 2],
    pub targets: [Mlp; 2],
    pub log_alpha: LogAlpha,
    pub replay: Replay,
    /// With `train.sac.context = "recent"`: every task's recent transitions.
    contexts: Option<RecentContexts>,
    critic_adam: Adam,
    encoder_adam: Adam,
    actor_adam: Adam,
    alpha_adam: Adam,
    settings: SacConfig,
    gamma: f64,
    /// `train.kl_weight`, on a PEARL encoder's posterior.
    kl_weight: f64,
    target_entropy: f64,
    input: ActionInput,
    /// Gradient steps owed but not yet taken (the fraction of `updates_per_step` × steps).
    owed: f64,
    ws: Workspace,
}

#[derive(Debug, Clone, Default)]
struct Workspace {
    batch: ReplayBatch,
    z: Mat,
    dz: Mat,
    /// With a meta-batch: dL/dz per context.
    dz_context: Mat,
    /// A PEARL posterior's `ε` per transition, and the KL's gradients.
    noise: Mat,
    dmu: Mat,
    dsigma: Mat,
    y: Vec<f64>,
    eps: Vec<f64>,
    eps_next: Vec<f64>,
    encoder: EncoderCache,
    loss: LossWorkspace,
    row: Vec<f64>,
    chunk: Vec<f64>,
}

impl Sac {
    /// Fresh critics (`agent.activation`, each from its own initialisation stream, `"critic-1"`
    /// and `"critic-2"`),
    /// targets equal to them, `α = 1`, an empty replay buffer.
    pub fn new(config: &Config, agent: &Agent, seed: u64) -> Sac {
        let s = config.train.sac.clone();
        let kind = config.kind();
        let d = kind.obs_dim();
        let latent = agent.latent_dim();
        let (input, extra, outputs, target_entropy) = if kind.continuous() {
            let (scale, dim) = (Scales::of(kind).action, kind.action_dim());
            // SAC's heuristic target entropy: minus the action's dimensions.
            (
                ActionInput::Continuous { scale, dim },
                dim,
                1,
                -(dim as f64),
            )
        } else {
            let n = agent.policy().outputs();
            (ActionInput::Discrete, 0, n, 0.98 * (n as f64).ln())
        };
        let mut sizes = vec![d + latent + extra];
        sizes.extend(&s.critic_hidden);
        sizes.push(outputs);
        let critic = |name: &str| {
            Mlp::new(
                &sizes,
                config.agent.activation,
                1.0,
                &mut init_stream(seed, name),
            )
        };
        let critics = [critic("critic-1"), critic("critic-2")];
        let lr = config.train.learning_rate;
        Sac {
            targets: critics.clone(),
            critic_adam: Adam::new(
                s.critic_learning_rate,
                critics[0].num_params() + critics[1].num_params(),
            ),
            encoder_adam: Adam::new(
                s.critic_learning_rate,
                agent.encoder().map_or(0, |e| e.num_params()),
            ),
            actor_adam: Adam::new(lr, agent.policy().num_params()),
            alpha_adam: Adam::new(s.critic_learning_rate, 1),
            critics,
            log_alpha: LogAlpha::default(),
            replay: Replay::new(s.replay_size, d, kind.action_dim(), agent.feature_width()),
            contexts: (s.context == SacContext::Recent).then(|| {
                let layout = agent
                    .probe_layout()
                    .expect("validated: recent contexts are a learned context's");
                RecentContexts {
                    rings: TaskContexts::new(
                        config.train_variants.len(),
                        s.context_buffer,
                        layout.per_step(kind),
                    ),
                    size: s.context_size.unwrap_or(agent.probe_steps()),
                }
            }),
            target_entropy: s.target_entropy.unwrap_or(target_entropy),
            gamma: config.train.gamma,
            kl_weight: config.train.kl_weight,
            input,
            settings: s,
            owed: 0.0,
            ws: Workspace::default(),
        }
    }

    /// Whether training must keep every episode's transitions ([`EpisodeBatch::history`]):
    /// the tasks' recent contexts are made of them.
    pub fn reads_transitions(&self) -> bool {
        self.contexts.is_some()
    }

    /// Store the batch's episodes (episode `e` of training variant `variant[e]`), then take
    /// the gradient steps they pay for. When [`Sac::reads_transitions`], the batch must hold
    /// every episode's transitions ([`EpisodeBatch::history`]; the trainer keeps them).
    pub fn update(
        &mut self,
        learner: &mut Learner,
        batch: &EpisodeBatch,
        variant: &[usize],
        update: usize,
        rng: &mut Rng,
    ) -> Result<UpdateStats> {
        let agent = &mut *learner.agent;
        let steps = self.store(agent, batch, variant);
        if self.replay.len() < self.settings.learning_starts {
            return Ok(UpdateStats::default());
        }
        self.owed += self.settings.updates_per_step * steps as f64;
        let n = self.owed.floor();
        self.owed -= n;
        let mut sum = UpdateStats::default();
        for _ in 0..n as usize {
            let s = self.gradient_step(agent, rng, update)?;
            sum.loss.loss += s.loss.loss;
            sum.loss.policy_loss += s.loss.policy_loss;
            sum.loss.value_loss += s.loss.value_loss;
            sum.loss.entropy += s.loss.entropy;
            sum.grad_norm += s.grad_norm;
        }
        if n > 0.0 {
            let k = 1.0 / n;
            sum.loss.loss *= k;
            sum.loss.policy_loss *= k;
            sum.loss.value_loss *= k;
            sum.loss.entropy *= k;
            sum.grad_norm *= k;
        }
        Ok(sum)
    }

    /// Every episode's steps into the replay buffer (the last one's next state is the batch's
    /// final observation), and with recent contexts its probe's and its own transitions into
    /// its task's; returns the steps stored.
    fn store(&mut self, agent: &Agent, batch: &EpisodeBatch, variant: &[usize]) -> usize {
        let buf = &batch.buffer;
        let kind = agent.kind();
        let d = kind.obs_dim();
        let mut recent = self.contexts.as_mut().map(|c| {
            let layout = agent.probe_layout().expect("validated: a learned context");
            let history = batch
                .history
                .as_ref()
                .expect("the batch keeps its transitions");
            (&mut c.rings, layout, history)
        });
        if let Some((rings, ..)) = &recent {
            self.ws.chunk.resize(rings.per(), 0.0);
        }
        let mut stored = 0;
        for e in 0..batch.len() {
            self.replay.start_episode(batch.features.row(e), variant[e]);
            if let Some((rings, layout, history)) = &mut recent {
                // The probe's features are transitions in the layout already.
                rings.extend(variant[e], batch.features.row(e));
                for t in &history[e] {
                    t.write_features(kind, *layout, &mut self.ws.chunk);
                    rings.push(variant[e], &self.ws.chunk);
                }
            }
            let rows = buf.episode_rows(e);
            self.ws.row.resize(buf.inputs.cols(), 0.0);
            agent
                .policy()
                .write_input(&batch.final_obs()[e], batch.z.row(e), &mut self.ws.row);
            for (k, &r) in rows.iter().enumerate() {
                let next = match rows.get(k + 1) {
                    Some(&n) => &buf.inputs.row(n)[..d],
                    None => &self.ws.row[..d],
                };
                let k = buf.action_dim;
                let index = [buf.actions[r] as f64];
                let action = if buf.continuous {
                    &buf.values[r * k..(r + 1) * k]
                } else {
                    &index
                };
                self.replay.push(Step {
                    obs: &buf.inputs.row(r)[..d],
                    action,
                    reward: buf.rewards[r],
                    next_obs: next,
                    terminated: buf.terminated[r],
                });
                stored += 1;
            }
        }
        stored
    }

    /// One gradient step of critics (and encoder), actor and temperature (module docs).
    fn gradient_step(
        &mut self,
        agent: &mut Agent,
        rng: &mut Rng,
        update: usize,
    ) -> Result<UpdateStats> {
        let m = self.settings.batch_size;
        let ws = &mut self.ws;
        match self.settings.meta_batch {
            None => self.replay.sample(m, rng, &mut ws.batch),
            Some(k) => self.replay.sample_episodes(k, m / k, rng, &mut ws.batch),
        }
        if let Some(c) = &self.contexts {
            let f = &mut ws.batch.features;
            f.set_shape(f.rows(), c.size * c.rings.per());
            for (j, &task) in ws.batch.tasks.iter().enumerate() {
                c.rings.draw(task, rng, f.row_mut(j));
            }
        }
        let per = ws.batch.per;
        let latent = agent.latent_dim();
        let pearl = agent.is_probabilistic();
        if agent.context_free() {
            ws.z.set_shape(m, latent);
            ws.z.fill(0.0);
        } else {
            // PEARL: z sampled from each transition's posterior, reparameterised.
            let noise = if pearl {
                ws.noise.set_shape(ws.batch.features.rows(), latent);
                for v in ws.noise.as_mut_slice() {
                    *v = StandardNormal.sample(rng);
                }
                Some(&ws.noise)
            } else {
                None
            };
            let z = agent.encode(&ws.batch.features, noise, &mut ws.encoder);
            spread(z, per, &mut ws.z);
        }
        ws.eps.clear();
        ws.eps_next.clear();
        if let ActionInput::Continuous { dim, .. } = self.input {
            // Row-major, `dim` per transition: a one-dimensional action draws as it always has.
            for _ in 0..m * dim {
                ws.eps_next.push(StandardNormal.sample(rng));
            }
            for _ in 0..m * dim {
                ws.eps.push(StandardNormal.sample(rng));
            }
        }
        let t = Transitions {
            obs: &ws.batch.obs,
            next_obs: &ws.batch.next_obs,
            actions: &ws.batch.actions,
            rewards: &ws.batch.rewards,
            terminated: &ws.batch.terminated,
            z: &ws.z,
        };
        let alpha = self.log_alpha.alpha();
        loss::soft_targets(
            agent.policy(),
            &self.targets,
            &t,
            self.input,
            alpha,
            self.gamma,
            &ws.eps_next,
            &mut ws.loss,
            &mut ws.y,
        );

        // Critics, and the encoder through z.
        self.critics.iter_mut().for_each(|c| c.zero_grad());
        let critic_loss = loss::critic_loss_and_backward(
            &mut self.critics,
            &t,
            self.input,
            &ws.y,
            &mut ws.loss,
            &mut ws.dz,
        );
        let [c0, c1] = &mut self.critics;
        let grad_norm = clip_and_step(
            &mut [c0 as &mut dyn Params, c1],
            &mut self.critic_adam,
            f64::INFINITY,
            update,
        )?;
        let mut kl = 0.0;
        if let Some(encoder) = agent.encoder_mut() {
            encoder.zero_grad();
            let dz = if per == 1 {
                &ws.dz
            } else {
                gather(&ws.dz, per, &mut ws.dz_context);
                &ws.dz_context
            };
            kl = context_backward(
                encoder,
                &ws.batch.features,
                &mut ws.encoder,
                dz,
                pearl.then_some(self.kl_weight),
                (&mut ws.dmu, &mut ws.dsigma),
            );
            clip_and_step(
                &mut [encoder],
                &mut self.encoder_adam,
                f64::INFINITY,
                update,
            )?;
        }

        // Actor, with z held at this step's contexts.
        agent.policy_mut().zero_grad();
        let actor = loss::actor_loss_and_backward(
            agent.policy_mut(),
            &mut self.critics,
            &t,
            self.input,
            alpha,
            &ws.eps,
            &mut ws.loss,
        );
        clip_and_step(
            &mut [agent.policy_mut()],
            &mut self.actor_adam,
            f64::INFINITY,
            update,
        )?;

        // Temperature.
        self.log_alpha.grad[0] = loss::temperature_grad(actor.mean_log_prob, self.target_entropy);
        clip_and_step(
            &mut [&mut self.log_alpha],
            &mut self.alpha_adam,
            f64::INFINITY,
            update,
        )?;

        for (target, critic) in self.targets.iter_mut().zip(&self.critics) {
            loss::soft_update(target, critic, self.settings.tau);
        }
        Ok(UpdateStats {
            loss: LossStats {
                loss: critic_loss + kl + actor.loss,
                policy_loss: actor.loss,
                value_loss: critic_loss,
                entropy: -actor.mean_log_prob,
                ..LossStats::default()
            },
            grad_norm,
        })
    }
}

/// The encoder's gradients from the critics' `dL/dz` (one row per context), and with
/// `kl_weight` (a PEARL posterior) from `kl_weight/C Σ_c KL(q(z | context_c) ‖ N(0, I))` over
/// the C contexts too (the encoder's cache
/// must hold the step's forward pass); returns that KL term (0 without it).
pub(super) fn context_backward(
    encoder: &mut Encoder,
    features: &Mat,
    cache: &mut EncoderCache,
    dz: &Mat,
    kl_weight: Option<f64>,
    (dmu, dsigma): (&mut Mat, &mut Mat),
) -> f64 {
    let Some(w) = kl_weight else {
        encoder.backward(features, cache, dz, None);
        return 0.0;
    };
    let (mu, sigma) = encoder
        .posterior(cache)
        .expect("a PEARL encoder's posterior");
    dmu.set_shape(mu.rows(), mu.cols());
    dmu.fill(0.0);
    dsigma.set_shape(mu.rows(), mu.cols());
    dsigma.fill(0.0);
    let kl = kl_to_standard_normal(mu, sigma, w / mu.rows() as f64, dmu, dsigma);
    encoder.backward(features, cache, dz, Some((&*dmu, &*dsigma)));
    kl
}

/// Each context's `z` (row `c` of `zc`) repeated for its `per` transitions: `z` row `r` is
/// `zc` row `r / per`.
pub(super) fn spread(zc: &Mat, per: usize, z: &mut Mat) {
    z.set_shape(zc.rows() * per, zc.cols());
    for r in 0..z.rows() {
        z.row_mut(r).copy_from_slice(zc.row(r / per));
    }
}

// Backward of `spread`: dL/dzc_c = Σ of dL/dz over the context's `per` rows.
pub(super) fn gather(dz: &Mat, per: usize, dzc: &mut Mat) {
    dzc.set_shape(dz.rows() / per, dz.cols());
    dzc.fill(0.0);
    for r in 0..dz.rows() {
        for (d, s) in dzc.row_mut(r / per).iter_mut().zip(dz.row(r)) {
            *d += s;
        }
    }
}
