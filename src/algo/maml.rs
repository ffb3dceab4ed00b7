//! First-order MAML (Finn et al. 2017, the first-order variant) on a context-free policy, top
//! to bottom:
//! 1. **Inner loop (adaptation)** to one variant: `K = train.inner_steps` times, roll out
//!    `E = train.inner_episodes` fresh episodes with the current parameters (sampled actions,
//!    no probe, `z ≡ 0`), compute the REINFORCE gradient `g` of [`super::loss_and_backward`]
//!    on them (the run's returns, baseline and normalisation within the task), clip its global
//!    norm to `train.grad_clip` and take a plain SGD step `θ ← θ − α g`, `α = train.inner_lr`
//!    (no momentum). Unclipped, the summed-over-steps REINFORCE gradient reaches norms of
//!    10–50 once episodes are long, and one step of α = 0.1 wrecks the policy.
//! 2. **Outer loss** per task: fresh `episodes_per_update / variants` episodes at the adapted
//!    parameters `θ'`, their REINFORCE gradient `∇L(θ')`.
//! 3. **Meta-update:** first-order MAML drops the second-order term of `dθ'/dθ`, so the
//!    meta-gradient is the mean over tasks of `∇L(θ')`, applied to the meta-parameters `θ`
//!    with global-norm clipping and Adam ([`super::clip_and_step`]).
//!
//! Every draw comes from a generator passed in (training's stream, or an evaluation's
//! [`crate::rng::Purpose::Adapt`] stream); nothing here reads a global.

use rand::RngCore;
use serde::{Deserialize, Serialize};

use super::{loss_and_backward, EpisodeInfo, LossStats, LossWorkspace, PgBatch};
use crate::agent::{ActionMode, Agent, AgentCache};
use crate::config::{InnerLoop, ResolvedVariant};
use crate::data::returns::{advantages, returns_to_go, Scratch};
use crate::error::{Error, Result};
use crate::nn::{clip_grad_norm, Mat, Params};
use crate::rng::{self, Purpose, Rng};
use crate::rollout::EpisodeBatch;

/// What an adaptation cost: episodes and environment steps collected, gradient steps taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Budget {
    pub episodes: usize,
    pub env_steps: usize,
    pub gradient_steps: usize,
}

impl Budget {
    pub fn add(&mut self, other: Budget) {
        self.episodes += other.episodes;
        self.env_steps += other.env_steps;
        self.gradient_steps += other.gradient_steps;
    }
}

/// Scratch buffers of the inner and outer loops (nothing here is state: a resumed run
/// starts with a fresh one).
#[derive(Debug, Clone, Default)]
pub struct Maml {
    pub batch: EpisodeBatch,
    cache: AgentCache,
    running: Vec<f64>,
    rtg: Vec<f64>,
    weights: Vec<f64>,
    groups: Vec<usize>,
    scratch: Scratch,
    ws: LossWorkspace,
    variant: Vec<usize>,
    hidden: Mat,
}

impl Maml {
    /// Roll out `n` episodes of `variant` with `agent` (sampled actions, recorded, no probe,
    /// `z ≡ 0`): episode `i` takes a seed `s_i` from `rng`, its parameters from
    /// `(s_i, Domain)` (a ranged variant draws them per episode) and its generator from
    /// `(s_i, Train)`. Returns the environment steps taken.
    pub fn rollout(
        &mut self,
        agent: &Agent,
        variant: &ResolvedVariant,
        rng: &mut Rng,
        n: usize,
    ) -> Result<usize> {
        assert!(agent.context_free(), "MAML's policy is context-free");
        let seeds: Vec<u64> = (0..n).map(|_| rng.next_u64()).collect();
        self.batch.reset(seeds.iter().map(|&s| {
            let params = variant.sample(&mut rng::derive(s, Purpose::Domain, 0, 0));
            (params, rng::derive(s, Purpose::Train, 0, 0))
        }))?;
        // No probe: the encoder's input is a row of zeros (its output is zeroed anyway).
        let b = &mut self.batch;
        b.features.set_shape(n, agent.feature_width());
        b.features.fill(0.0);
        b.probe_features.set_shape(n, 0);
        b.z.set_shape(n, agent.latent_dim());
        b.z.fill(0.0);
        b.noise.set_shape(0, agent.latent_dim());
        Ok(b.run(agent, &mut self.cache, ActionMode::Sample, true))
    }

    /// The REINFORCE gradient of the last [`Maml::rollout`] (one task: baseline and
    /// normalisation over its episodes), written into `agent`'s gradients (zeroed first).
    pub fn gradient(&mut self, agent: &mut Agent, inner: &InnerLoop) -> LossStats {
        let b = self.batch.len();
        let buf = &self.batch.buffer;
        returns_to_go(
            &buf.rewards,
            &buf.episode,
            b,
            inner.gamma,
            &mut self.running,
            &mut self.rtg,
        );
        self.groups.clear();
        self.groups.resize(buf.len(), 0);
        advantages(
            &self.rtg,
            &buf.timestep,
            &self.groups,
            1,
            inner.advantages,
            &mut self.scratch,
            &mut self.weights,
        );
        self.weights.iter_mut().for_each(|a| *a /= b as f64);
        self.variant.clear();
        self.variant.resize(b, 0);
        self.hidden.set_shape(b, 0);
        let episodes = EpisodeInfo {
            variant: &self.variant,
            variants: 1,
            hidden: &self.hidden,
        };
        let pg = PgBatch {
            features: &self.batch.features,
            probes: &self.batch.probe_features,
            noise: None,
            weights: &self.weights,
            entropy_coef: inner.entropy_coef,
            pg_to_encoder: false,
            probe_weight: 0.0,
            probe_entropy: 0.0,
            episodes: &episodes,
        };
        agent.zero_grad();
        loss_and_backward(agent, &mut self.batch.buffer, &pg, &mut [], &mut self.ws)
    }

    /// Adapt `agent` to `variant` in place: the inner loop (module docs, step 1), every draw
    /// from `rng`. A NaN or infinity stops it, naming `update` (0 outside training).
    pub fn adapt(
        &mut self,
        agent: &mut Agent,
        variant: &ResolvedVariant,
        rng: &mut Rng,
        inner: &InnerLoop,
        update: usize,
    ) -> Result<Budget> {
        let mut budget = Budget::default();
        for _ in 0..inner.steps {
            budget.env_steps += self.rollout(agent, variant, rng, inner.episodes)?;
            budget.episodes += inner.episodes;
            self.gradient(agent, inner);
            clip_grad_norm(&mut [agent as &mut dyn Params], inner.clip);
            sgd_step(agent, inner.lr, update)?;
            budget.gradient_steps += 1;
        }
        Ok(budget)
    }
}

/// The episodes an algorithm collected itself (MAML: per task, the inner loop's and the
/// outer loss's), for the trainer's book-keeping.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Collected {
    /// Per training variant, the mean return of the post-adaptation (outer) episodes.
    pub returns: Vec<f64>,
    pub budget: Budget,
}

impl Maml {
    /// One meta-update over `variants` (module docs, steps 1–3): per task, a stream of its
    /// own seeded from `rng`, the inner loop from `θ`, `episodes_per_update / variants` outer
    /// episodes at `θ'` and their gradient; the mean gradient takes one clipped Adam step on
    /// `θ` (`learner.adam`).
    pub fn meta_update(
        &mut self,
        learner: &mut super::Learner,
        variants: &[ResolvedVariant],
        cfg: &crate::config::TrainConfig,
        update: usize,
        rng: &mut Rng,
    ) -> Result<(super::UpdateStats, Collected)> {
        let agent = &mut *learner.agent;
        let inner = agent
            .adaptation()
            .ok_or_else(|| Error::Internal("a MAML update of an agent without one".into()))?;
        let nv = variants.len();
        let outer = cfg.episodes_per_update / nv;
        let theta = agent.flat_params();
        let mut meta_grad = vec![0.0; theta.len()];
        let mut collected = Collected {
            returns: vec![0.0; nv],
            budget: Budget::default(),
        };
        let mut loss = LossStats::default();
        for (v, variant) in variants.iter().enumerate() {
            // A task's draws come from a stream of its own, seeded from the training stream.
            let mut task = rng::derive(rng.next_u64(), Purpose::Train, 0, 0);
            agent.set_flat_params(&theta).map_err(Error::Internal)?;
            let spent = &mut collected.budget;
            spent.add(self.adapt(agent, variant, &mut task, &inner, update)?);
            spent.env_steps += self.rollout(agent, variant, &mut task, outer)?;
            spent.episodes += outer;
            let stats = self.gradient(agent, &inner);
            if !stats.loss.is_finite() {
                return Err(Error::Diverged(format!(
                    "update {update}: the loss is {}",
                    stats.loss
                )));
            }
            loss.loss += stats.loss / nv as f64;
            loss.entropy += stats.entropy / nv as f64;
            for (m, g) in meta_grad.iter_mut().zip(agent.flat_grads()) {
                *m += g / nv as f64;
            }
            collected.returns[v] = self.batch.returns.iter().sum::<f64>() / outer as f64;
        }
        agent.set_flat_params(&theta).map_err(Error::Internal)?;
        set_flat_grads(agent, &meta_grad);
        let grad_norm = super::clip_and_step(&mut [agent], learner.adam, cfg.grad_clip, update)?;
        Ok((super::UpdateStats { loss, grad_norm }, collected))
    }
}

/// `θ ← θ − lr · ∇θ` with the gradients `agent` holds.
pub fn sgd_step(agent: &mut Agent, lr: f64, update: usize) -> Result<()> {
    agent.visit_mut(&mut |p, g| {
        for (p, g) in p.iter_mut().zip(g.iter()) {
            *p -= lr * g;
        }
    });
    if !agent.all_finite() {
        return Err(Error::Diverged(format!(
            "update {update}: the inner loop made a parameter or gradient NaN or infinite"
        )));
    }
    Ok(())
}

/// Overwrite `agent`'s gradients with `grads` (in [`Params::flat_grads`]' layout).
pub fn set_flat_grads(agent: &mut Agent, grads: &[f64]) {
    assert_eq!(
        grads.len(),
        agent.num_params(),
        "one gradient per parameter"
    );
    let mut offset = 0;
    agent.visit_mut(&mut |_, g| {
        g.copy_from_slice(&grads[offset..offset + g.len()]);
        offset += g.len();
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::nn::gradcheck::numeric_grad;

    pub(crate) fn maml_config() -> Config {
        let mut c = Config::from_json(
            r#"{"train_variants": [{"name": "a"}, {"name": "rev", "params": {"force_mag": -10}}],
                "agent": {"method": "maml", "policy_hidden": [8]},
                "train": {"inner_steps": 2, "inner_lr": 0.05, "inner_episodes": 3}}"#,
        )
        .unwrap();
        c.validate().unwrap();
        c.train.policy_head_init = 1.0;
        c
    }

    /// The loss of `agent` on the workspace's last batch, as a function of its parameters.
    fn loss_at(m: &mut Maml, agent: &Agent, inner: &InnerLoop, theta: &[f64]) -> f64 {
        let mut a = agent.clone();
        a.set_flat_params(theta).unwrap();
        m.gradient(&mut a, inner).loss
    }

    /// One inner step on a fixed batch is `θ − α ∇L(θ)`, the gradient checked against central
    /// differences of the REINFORCE loss (an adaptation with the wrong sign fails here).
    #[test]
    fn one_inner_step_is_sgd_on_the_reinforce_gradient() {
        let config = maml_config();
        let agent = Agent::new(&config, 0);
        assert!(agent.context_free() && agent.adaptation().is_some());
        let inner = InnerLoop {
            steps: 1,
            ..agent.adaptation().unwrap()
        };
        let variant = &config.variants(true, false)[1];
        let mut m = Maml::default();
        let rng = rng::derive(5, Purpose::Adapt, 0, 0);
        m.rollout(&agent, variant, &mut rng.clone(), inner.episodes)
            .unwrap();
        assert!(m.batch.buffer.len() > 20);
        // The policy's gradient by central differences (the encoder's is 0: z ≡ 0).
        let mut theta = agent.flat_params();
        let numeric = numeric_grad(&mut theta, 1e-6, |t| loss_at(&mut m, &agent, &inner, t));
        let mut adapted = agent.clone();
        let mut once = m.clone();
        let budget = once
            .adapt(&mut adapted, variant, &mut rng.clone(), &inner, 0)
            .unwrap();
        assert_eq!(budget.gradient_steps, 1);
        // (`adapt` rolls out its own batch: from the same generator, the same one.)
        assert_eq!(once.batch.buffer.actions, m.batch.buffer.actions);
        let after = adapted.flat_params();
        let norm = numeric.iter().map(|g| g * g).sum::<f64>().sqrt();
        let scale = if norm > inner.clip {
            inner.clip / (norm + 1e-12)
        } else {
            1.0
        };
        let mut worst: f64 = 0.0;
        for i in 0..theta.len() {
            let want = theta[i] - inner.lr * scale * numeric[i];
            worst = worst.max((after[i] - want).abs());
        }
        assert!(worst < 1e-8, "θ' − (θ − α g_numeric): max {worst:.3e}");
        assert!(
            numeric.iter().any(|g| g.abs() > 1e-3),
            "a gradient that is not zero"
        );
        // The step lowers the surrogate loss on the same batch (to first order: α small).
        let before = loss_at(&mut m, &agent, &inner, &theta);
        let later = loss_at(&mut m, &agent, &inner, &after);
        assert!(later < before, "loss {before} → {later}");
    }

    /// The inner loss weighs each step by its normalised advantage over the task's `B`
    /// episodes (REINFORCE's scale: a sum over steps, a mean over episodes), so the squared
    /// weights sum to `n / B²` for `n` rows — the step size `α` means what it means for
    /// REINFORCE. (Dropping the `1/B`, or a `%` in its place, scales the inner step by `B`.)
    #[test]
    fn the_inner_weights_are_normalised_advantages_over_the_episodes() {
        let config = maml_config();
        let mut agent = Agent::new(&config, 0);
        let inner = agent.adaptation().unwrap();
        let variant = &config.variants(true, false)[0];
        let mut m = Maml::default();
        let mut rng = rng::derive(5, Purpose::Adapt, 0, 0);
        m.rollout(&agent, variant, &mut rng, inner.episodes)
            .unwrap();
        m.gradient(&mut agent, &inner);
        let (n, b) = (m.weights.len(), inner.episodes as f64);
        assert!(n > 20, "{n} rows");
        let sum: f64 = m.weights.iter().sum();
        let squares: f64 = m.weights.iter().map(|w| w * w).sum();
        assert!(
            sum.abs() < 1e-9,
            "normalised: the weights sum to 0, not {sum}"
        );
        // (The normalisation divides by the standard deviation plus 1e-8.)
        let ratio = squares * b * b / n as f64;
        assert!((ratio - 1.0).abs() < 1e-6, "Σw²·B²/n = {ratio}");
    }

    /// Adaptation is a function of the generator: the same draws give the same parameters, and
    /// its budget is K gradient steps on K·E episodes.
    #[test]
    fn adaptation_is_reproducible_and_counts_its_budget() {
        let config = maml_config();
        let agent = Agent::new(&config, 0);
        let inner = agent.adaptation().unwrap();
        let variant = &config.variants(true, false)[0];
        let run = || {
            let mut a = agent.clone();
            let mut rng = rng::derive(1, Purpose::Adapt, 0, 0);
            let b = Maml::default()
                .adapt(&mut a, variant, &mut rng, &inner, 0)
                .unwrap();
            (a.flat_params(), b)
        };
        let (p1, b1) = run();
        let (p2, b2) = run();
        assert_eq!(p1, p2);
        assert_eq!(b1, b2);
        assert_eq!(b1.gradient_steps, 2);
        assert_eq!(b1.episodes, 6);
        assert!(b1.env_steps >= 6);
        assert_ne!(p1, agent.flat_params(), "adaptation changes the parameters");
    }

    /// The meta-update steps *against* the mean over tasks of each task's gradient at its
    /// adapted parameters, from the streams it draws: Adam's first step moves every
    /// parameter by the learning rate opposite to that mean's sign (clipping scales it, never
    /// flips it). A reference built from the same pieces; a negated or dropped meta-gradient
    /// fails it (its scale is Adam's to absorb: the mean's 1/tasks is not checked here).
    #[test]
    fn the_meta_update_descends_the_mean_of_the_adapted_gradients() {
        let c = maml_config();
        let variants = c.variants(true, false);
        let mut agent = Agent::new(&c, 0);
        let theta = agent.flat_params();
        let inner = agent.adaptation().unwrap();
        let mut rng = rng::derive(9, Purpose::Train, 0, 0);
        let mut reference = rng.clone();
        let mut m = Maml::default();
        let outer = c.train.episodes_per_update / variants.len();
        let mut want = vec![0.0; theta.len()];
        for v in &variants {
            let mut task = rng::derive(reference.next_u64(), Purpose::Train, 0, 0);
            agent.set_flat_params(&theta).unwrap();
            m.adapt(&mut agent, v, &mut task, &inner, 1).unwrap();
            m.rollout(&agent, v, &mut task, outer).unwrap();
            m.gradient(&mut agent, &inner);
            for (w, g) in want.iter_mut().zip(agent.flat_grads()) {
                *w += g / variants.len() as f64;
            }
        }
        agent.set_flat_params(&theta).unwrap();
        let mut adam = crate::nn::Adam::new(c.train.learning_rate, theta.len());
        let mut learner = super::super::Learner {
            agent: &mut agent,
            objectives: &mut [],
            adam: &mut adam,
            critic: None,
        };
        m.meta_update(&mut learner, &variants, &c.train, 1, &mut rng)
            .unwrap();
        let mut moved = 0;
        for ((after, before), g) in agent.flat_params().iter().zip(&theta).zip(&want) {
            if g.abs() > 1e-9 {
                assert_eq!((after - before).signum(), -g.signum(), "g = {g}");
                moved += 1;
            } else if *g == 0.0 {
                // (The weights on z ≡ 0 have no gradient, and Adam leaves them.)
                assert_eq!(after, before);
            }
        }
        assert!(moved > theta.len() / 3, "{moved} of {} moved", theta.len());
    }
}
