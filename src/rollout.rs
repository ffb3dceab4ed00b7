//! Batches of episodes run in lockstep: every step, the still-running episodes' policy inputs
//! form one matrix and go through the policy in one forward pass.
//!
//! An episode is: a probe (its own reset and `probe_steps` transitions), one encoder pass for
//! `z`, then a fresh reset and the episode proper with `z` fixed. Each episode has its own
//! generator, so its draws do not depend on the other episodes in the batch. In training a
//! probabilistic encoder's `z` is a sample: the episode draws its noise `ε` from its generator
//! between the probe and the episode proper (deterministic encoders draw nothing).

use crate::agent::probe_policy::PROBE_INPUT;
use crate::agent::{
    choose, sampler::log_prob, ActionMode, Agent, AgentCache, Policy, ProbeNet, OBS_DIM,
};
use crate::config::ProbePolicy;
use crate::data::{Buffer, Probe, ProbeLayout};
use crate::env::{Action, CartPole, CartPoleParams, ParamError};
use crate::nn::Mat;
use crate::rng::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Workspace for a batch of `B` episodes, reused from batch to batch.
#[derive(Debug, Clone, Default)]
pub struct EpisodeBatch {
    pub envs: Vec<CartPole>,
    pub rngs: Vec<Rng>,
    probes: Vec<Probe>,
    /// `(B, input_width)` encoder inputs: the probes' features (or the oracle's parameters).
    pub features: Mat,
    /// `(B, probe_steps · 9)` the probes' transitions in the plain layout (for decoders).
    pub probe_features: Mat,
    /// `(B, latent_dim)` contexts the episodes run with (overwrite to ablate).
    pub z: Mat,
    /// `(B, latent_dim)` the noise `ε ~ N(0, I)` of a probabilistic encoder's sampled `z`
    /// ([`EpisodeBatch::encode_sampled`]); no rows when `z` was not sampled.
    pub noise: Mat,
    /// Recorded steps (only when `run` is asked to record).
    pub buffer: Buffer,
    /// Undiscounted return of each episode.
    pub returns: Vec<f64>,
    /// Steps of each episode (probe excluded).
    pub lengths: Vec<usize>,
    obs: Vec<[f64; 4]>,
    active: Vec<usize>,
}

impl EpisodeBatch {
    /// Start a batch: one environment per `(params, rng)`.
    pub fn reset(
        &mut self,
        episodes: impl IntoIterator<Item = (CartPoleParams, Rng)>,
    ) -> Result<(), ParamError> {
        self.envs.clear();
        self.rngs.clear();
        for (params, rng) in episodes {
            self.envs.push(CartPole::new(params)?);
            self.rngs.push(rng);
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Collect every episode's probe into `features`; returns the environment steps taken.
    pub fn collect_probes(
        &mut self,
        agent: &Agent,
        probe_policy: ProbePolicy,
        cache: &mut AgentCache,
    ) -> usize {
        let n = self.len();
        let steps = agent.probe_steps();
        self.features.set_shape(n, agent.feature_width());
        self.probe_features
            .set_shape(n, Probe::feature_len(steps, ProbeLayout::Plain));
        if self.probes.first().is_some_and(|p| p.steps() != steps) {
            self.probes.clear();
        }
        self.probes.resize_with(n, || Probe::new(steps));
        let zero_z = vec![0.0; agent.latent_dim()];
        let mut row = Mat::zeros(1, OBS_DIM + agent.latent_dim());
        let mut probe_row = Mat::zeros(
            usize::from(probe_policy == ProbePolicy::Learned),
            PROBE_INPUT,
        );
        for i in 0..n {
            let probe = &mut self.probes[i];
            let (env, rng) = (&mut self.envs[i], &mut self.rngs[i]);
            match probe_policy {
                ProbePolicy::Random => probe.collect(env, rng, Probe::random_action),
                ProbePolicy::ZeroContext => probe.collect(env, rng, |obs, rng| {
                    Policy::write_input(obs, &zero_z, row.row_mut(0));
                    let logits = agent.policy.forward(row.view(), &mut cache.policy);
                    Action::from_index(choose(logits.row(0), ActionMode::Sample, rng))
                }),
                // Sampled from the probe network with the episode's (or trial's) own generator,
                // in training and evaluation alike: trials stay reproducible and paired.
                ProbePolicy::Learned => {
                    let net = agent
                        .probe
                        .as_ref()
                        .expect("a learned probe policy has a network");
                    let mut t = 0;
                    probe.collect(env, rng, |obs, rng| {
                        ProbeNet::write_input(obs, t, steps, probe_row.row_mut(0));
                        t += 1;
                        let logits = net.forward(&probe_row, &mut cache.probe.mlp);
                        Action::from_index(choose(logits.row(0), ActionMode::Sample, rng))
                    })
                }
            }
            agent.write_input(probe, env.params(), self.features.row_mut(i));
            probe.write_features(ProbeLayout::Plain, self.probe_features.row_mut(i));
        }
        n * steps
    }

    /// `z = encoder(features)` for every episode: a probabilistic encoder's posterior mean
    /// (evaluation).
    pub fn encode(&mut self, agent: &Agent, cache: &mut AgentCache) {
        self.noise.set_shape(0, agent.latent_dim());
        let z = agent.encode(&self.features, None, &mut cache.encoder);
        self.z.copy_from(z);
    }

    /// `z` for training: a probabilistic encoder's sample `μ + σ ⊙ ε`, each episode drawing
    /// its `ε` (`latent_dim` standard normals) from its own generator, kept in `noise` for the
    /// loss; for a deterministic encoder no draw, the same as [`EpisodeBatch::encode`].
    pub fn encode_sampled(&mut self, agent: &Agent, cache: &mut AgentCache) {
        if !agent.encoder.is_probabilistic() {
            return self.encode(agent, cache);
        }
        let (n, l) = (self.len(), agent.latent_dim());
        self.noise.set_shape(n, l);
        for (i, rng) in self.rngs.iter_mut().enumerate() {
            for v in self.noise.row_mut(i) {
                *v = StandardNormal.sample(rng);
            }
        }
        let z = agent.encode(&self.features, Some(&self.noise), &mut cache.encoder);
        self.z.copy_from(z);
    }

    /// The noise of the last [`EpisodeBatch::encode_sampled`], if `z` was sampled.
    pub fn noise(&self) -> Option<&Mat> {
        (self.noise.rows() > 0).then_some(&self.noise)
    }

    /// Run every episode to termination or truncation with its `z`; returns environment steps.
    /// With `record`, every step's policy input, action, log-probability, reward and end flags
    /// are kept in `buffer`.
    pub fn run(
        &mut self,
        agent: &Agent,
        cache: &mut AgentCache,
        mode: ActionMode,
        record: bool,
    ) -> usize {
        let n = self.len();
        assert_eq!(self.z.rows(), n, "one context per episode");
        let cols = OBS_DIM + agent.latent_dim();
        assert_eq!(self.z.cols(), agent.latent_dim(), "context width");
        self.buffer.clear(cols);
        self.returns.clear();
        self.returns.resize(n, 0.0);
        self.lengths.clear();
        self.lengths.resize(n, 0);
        self.obs.clear();
        self.active.clear();
        for i in 0..n {
            let obs = self.envs[i].reset(&mut self.rngs[i]);
            self.obs.push(obs);
            self.active.push(i);
        }
        let mut total = 0;
        while !self.active.is_empty() {
            let k = self.active.len();
            let start = if record { self.buffer.inputs.rows() } else { 0 };
            self.buffer.inputs.set_rows(start + k);
            for (j, &i) in self.active.iter().enumerate() {
                let row = self.buffer.inputs.row_mut(start + j);
                Policy::write_input(&self.obs[i], self.z.row(i), row);
            }
            let logits = agent
                .policy
                .forward(self.buffer.inputs.rows_view(start, k), &mut cache.policy);
            let mut still = 0;
            for j in 0..k {
                let i = self.active[j];
                let a = choose(logits.row(j), mode, &mut self.rngs[i]);
                let step = self.envs[i].step(Action::from_index(a));
                if record {
                    let lp = log_prob(logits.row(j), a);
                    let (t, r) = (self.lengths[i], step.reward);
                    self.buffer
                        .push(i, t, a, lp, r, step.terminated, step.truncated);
                }
                self.returns[i] += step.reward;
                self.lengths[i] += 1;
                self.obs[i] = step.obs;
                if !(step.terminated || step.truncated) {
                    self.active[still] = i;
                    still += 1;
                }
            }
            self.active.truncate(still);
            total += k;
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{derive, Purpose};

    fn agent() -> Agent {
        let mut cfg = crate::config::Config::from_json(
            r#"{"train_variants": [{"name": "a"}],
                "agent": {"encoder_hidden": [6], "policy_hidden": [6]}}"#,
        )
        .unwrap();
        cfg.train.policy_head_init = 1.0;
        Agent::new(&cfg, &mut derive(0, Purpose::Init, 0, 0))
    }

    #[test]
    fn zero_context_probe_acts_with_the_policy() {
        let mut agent = agent();
        let last = agent.policy.net.layers.len() - 1;
        agent.policy.net.layers[last].b = vec![-50.0, 50.0]; // always push right
        let mut batch = EpisodeBatch::default();
        let p = CartPoleParams::default();
        batch.reset([(p, derive(1, Purpose::Eval, 0, 0))]).unwrap();
        let mut cache = agent.new_cache();
        let steps = batch.collect_probes(&agent, ProbePolicy::ZeroContext, &mut cache);
        assert_eq!(steps, 15);
        let probe = &batch.probes[0];
        assert!(probe
            .transitions()
            .iter()
            .all(|t| t.action == Action::Right));
        // The random probe policy mixes actions.
        batch.reset([(p, derive(1, Purpose::Eval, 0, 0))]).unwrap();
        batch.collect_probes(&agent, ProbePolicy::Random, &mut cache);
        let rights = batch.probes[0]
            .transitions()
            .iter()
            .filter(|t| t.action == Action::Right)
            .count();
        assert!(rights > 0 && rights < 15);
    }

    /// A learned probe acts with its network, sampling with each episode's own generator:
    /// the same generators give the same probes (trials stay reproducible).
    #[test]
    fn learned_probe_acts_with_its_network_and_own_generator() {
        let cfg = crate::config::Config::from_json(
            r#"{"train_variants": [{"name": "a"}],
                "agent": {"encoder_hidden": [6], "policy_hidden": [6],
                          "probe_policy": "learned", "probe_hidden": [3]}}"#,
        )
        .unwrap();
        cfg.validate().unwrap();
        let mut agent = Agent::new(&cfg, &mut derive(0, Purpose::Init, 0, 0));
        let p = CartPoleParams::default();
        let mut cache = agent.new_cache();
        let probes = |agent: &Agent, cache: &mut AgentCache| {
            let mut batch = EpisodeBatch::default();
            batch
                .reset((0..3).map(|i| (p, derive(1, Purpose::Eval, 0, i))))
                .unwrap();
            assert_eq!(batch.collect_probes(agent, ProbePolicy::Learned, cache), 45);
            batch.probe_features.clone()
        };
        let first = probes(&agent, &mut cache);
        assert_eq!(first, probes(&agent, &mut cache));
        let net = &mut agent.probe.as_mut().unwrap().net;
        let last = net.layers.len() - 1;
        net.layers[last].b = vec![-50.0, 50.0]; // always push right
        let pushed = probes(&agent, &mut cache);
        assert!((0..3).all(|e| pushed.row(e).chunks(9).all(|c| c[4] == 1.0)));
    }

    #[test]
    fn lockstep_episodes_match_their_own_generators() {
        // An episode's return does not depend on which other episodes share its batch.
        let agent = agent();
        let mut cache = agent.new_cache();
        let p = CartPoleParams::default();
        let run = |n: usize, cache: &mut AgentCache| {
            let mut b = EpisodeBatch::default();
            b.reset((0..n).map(|i| (p, derive(2, Purpose::Eval, 0, i as u64))))
                .unwrap();
            b.collect_probes(&agent, ProbePolicy::Random, cache);
            b.encode(&agent, cache);
            b.run(&agent, cache, ActionMode::Sample, true);
            b.returns.clone()
        };
        let nine = run(9, &mut cache);
        let two = run(2, &mut cache);
        assert_eq!(&nine[..2], &two[..]);
    }
}
