//! Batches of episodes run in lockstep: every step, the still-running episodes' policy inputs
//! form one matrix and go through the policy in one forward pass.
//!
//! An episode is: a probe (its own reset and `probe_steps` transitions), one encoder pass for
//! `z`, then a fresh reset and the episode proper with `z` fixed. Each episode has its own
//! generator, so its draws do not depend on the other episodes in the batch. In training a
//! probabilistic encoder's `z` is a sample: the episode draws its noise `ε` from its generator
//! between the probe and the episode proper (deterministic encoders draw nothing).
//!
//! In evaluation an episode may re-encode online ([`EpisodeBatch::run_reencoding`],
//! `agent.reencode_every K`): after every `K` steps of the episode proper, `z` becomes the
//! encoder's output (a PEARL posterior's mean) for the episode's *window*, its most recent
//! `probe_steps` transitions in the probe's layout — the tail of the probe followed by the
//! episode's own transitions until the episode has `probe_steps` of them. Training never
//! re-encodes.
//!
//! RL² (`agent.method = "rl2"`, [`crate::agent::rl2`]): `z` is the GRU state after the probe,
//! and the episode proper steps the same GRU from it ([`EpisodeBatch::run`]), one lockstep
//! GRU step per environment step; `buffer`'s inputs are then the GRU's step inputs.

use crate::agent::probe_policy::PROBE_INPUT;
use crate::agent::rl2::{self, RL2_INPUT};
use crate::agent::{
    choose, sampler::log_prob, ActionMode, Agent, AgentCache, PolicyTape, ProbeNet, Rl2Cache,
    Rl2Net,
};
use crate::config::ContextKind;
use crate::config::ProbePolicy;
use crate::data::{Buffer, Probe, ProbeLayout, Transition};
use crate::env::{Act, EnvParams, ParamError, World};
use crate::nn::Mat;
use crate::rng::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Workspace for a batch of `B` episodes, reused from batch to batch.
#[derive(Debug, Clone, Default)]
pub struct EpisodeBatch {
    pub envs: Vec<World>,
    pub rngs: Vec<Rng>,
    probes: Vec<Probe>,
    /// `(B, input_width)` encoder inputs: the probes' features (or the oracle's parameters).
    pub features: Mat,
    /// `(B, probe_steps · per_step)` the probes' transitions in the plain layout (for decoders
    /// and the learned probe policy).
    pub probe_features: Mat,
    /// `(B, latent_dim)` contexts the episodes run with (overwrite to ablate).
    pub z: Mat,
    /// `(B, latent_dim)` the noise `ε ~ N(0, I)` of a probabilistic encoder's sampled `z`
    /// ([`EpisodeBatch::encode_sampled`]); no rows when `z` was not sampled.
    pub noise: Mat,
    /// Recorded steps (only when `run` is asked to record).
    pub buffer: Buffer,
    /// The policy's activations on the recorded steps, for the update to reuse (a learned or
    /// oracle context; RL² records none).
    pub tape: PolicyTape,
    /// Undiscounted return of each episode.
    pub returns: Vec<f64>,
    /// Steps of each episode (probe excluded).
    pub lengths: Vec<usize>,
    /// When set and raised (a signal handler's flag), the episodes stop at the next lockstep
    /// step, unfinished: the caller must discard the returns ([`EpisodeBatch::stopped`]).
    pub stop: Option<&'static std::sync::atomic::AtomicBool>,
    obs: Vec<crate::env::Obs>,
    active: Vec<usize>,
    /// Re-encoding windows, `probe_steps` transitions per episode (episode `i`'s at
    /// `i · probe_steps ..`), each a ring whose oldest transition is at `window_start[i]`.
    windows: Vec<Transition>,
    window_start: Vec<usize>,
    /// `(due episodes, input_width)` the windows as one encoder input.
    window_features: Mat,
    /// RL²: the running episodes' GRU states (row `j` is `active[j]`'s), and each episode's
    /// previous action and reward.
    h: Mat,
    prev_action: Vec<usize>,
    prev_reward: Vec<f64>,
}

impl EpisodeBatch {
    /// Whether [`EpisodeBatch::stop`] was raised: the last run ended early, its returns are
    /// not the episodes'.
    pub fn stopped(&self) -> bool {
        self.stop
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Start a batch: one environment per `(params, rng)`.
    pub fn reset(
        &mut self,
        episodes: impl IntoIterator<Item = (EnvParams, Rng)>,
    ) -> Result<(), ParamError> {
        self.envs.clear();
        self.rngs.clear();
        for (params, rng) in episodes {
            self.envs.push(World::new(params)?);
            self.rngs.push(rng);
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// The probes of the last [`EpisodeBatch::collect_probes`].
    pub fn probes(&self) -> &[Probe] {
        &self.probes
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
        self.probe_features.set_shape(
            n,
            Probe::feature_len(steps, ProbeLayout::Plain, agent.kind()),
        );
        if self.probes.first().is_some_and(|p| p.steps() != steps) {
            self.probes.clear();
        }
        self.probes.resize_with(n, || Probe::new(steps));
        let zero_z = vec![0.0; agent.latent_dim()];
        let mut row = Mat::zeros(1, agent.policy.obs_dim() + agent.latent_dim());
        let mut probe_row = Mat::zeros(
            usize::from(probe_policy == ProbePolicy::Learned),
            PROBE_INPUT,
        );
        for i in 0..n {
            let probe = &mut self.probes[i];
            let (env, rng) = (&mut self.envs[i], &mut self.rngs[i]);
            match probe_policy {
                ProbePolicy::Random => {
                    let space = env.params().action_space();
                    probe.collect(env, rng, |_, rng| space.sample(rng))
                }
                ProbePolicy::ZeroContext => probe.collect(env, rng, |obs, rng| {
                    agent.policy.write_input(obs, &zero_z, row.row_mut(0));
                    let out = agent.policy.forward(row.view(), &mut cache.policy);
                    agent.policy.act(out.row(0), ActionMode::Sample, rng)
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
                        Act::Discrete(choose(logits.row(0), ActionMode::Sample, rng))
                    })
                }
            }
            agent.write_input(probe, &env.params(), self.features.row_mut(i));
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
    /// loss; for a deterministic encoder, or a context-free agent (whose `z` is 0 whatever
    /// the encoder: its settings must not move the episodes' draws), no draw, the same as
    /// [`EpisodeBatch::encode`].
    pub fn encode_sampled(&mut self, agent: &Agent, cache: &mut AgentCache) {
        if !agent.encoder.is_probabilistic() || agent.context_free() {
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

    /// Each episode's last observation after [`EpisodeBatch::run`]: the next-state `s_T` of its
    /// last step (where a value method bootstraps when the episode was truncated).
    pub fn final_obs(&self) -> &[crate::env::Obs] {
        &self.obs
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
        self.run_reencoding(agent, cache, mode, record, 0)
    }

    /// Reset every episode's environment from its generator and clear the returns, lengths
    /// and the buffer (rows of `cols` numbers): the start of `run_reencoding` and `run_rl2`.
    fn start_episodes(&mut self, cols: usize) {
        let n = self.len();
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
    }

    /// [`EpisodeBatch::run`], re-encoding every `every` steps (0: never, the same as `run`):
    /// before step `t` of the episode proper, for `t` a positive multiple of `every`, every
    /// episode still running (all of them are at step `t`: they step in lockstep) gets
    /// `z = encoder(window)` in one batched encoder pass, the window being its last
    /// `probe_steps` transitions of probe and episode together (oldest first, the probe's
    /// layout). Needs [`EpisodeBatch::collect_probes`] first (the windows start as the probes)
    /// and a learned context. `buffer`'s policy inputs show the `z` each step acted on.
    pub fn run_reencoding(
        &mut self,
        agent: &Agent,
        cache: &mut AgentCache,
        mode: ActionMode,
        record: bool,
        every: usize,
    ) -> usize {
        if let Some(net) = &agent.rl2 {
            assert_eq!(every, 0, "RL² is never re-encoded");
            return self.run_rl2(net, &mut cache.rl2, mode, record);
        }
        let n = self.len();
        assert_eq!(self.z.rows(), n, "one context per episode");
        let obs_dim = agent.policy.obs_dim();
        let cols = obs_dim + agent.latent_dim();
        assert_eq!(self.z.cols(), agent.latent_dim(), "context width");
        self.start_episodes(cols);
        let steps = agent.probe_steps();
        if every > 0 {
            assert_eq!(
                agent.context(),
                ContextKind::Learned,
                "only a learned context is re-encoded"
            );
            assert_eq!(self.probes.len(), n, "re-encoding starts from the probes");
            self.windows.clear();
            for probe in &self.probes[..n] {
                self.windows.extend_from_slice(probe.transitions());
            }
            self.window_start.clear();
            self.window_start.resize(n, 0);
        }
        if record {
            self.tape.start(&agent.policy);
        }
        let mut total = 0;
        let mut t = 0; // steps taken by every active episode (lockstep)
        while !self.active.is_empty() && !self.stopped() {
            if every > 0 && t > 0 && t % every == 0 {
                self.reencode(agent, cache);
            }
            let k = self.active.len();
            let start = if record { self.buffer.inputs.rows() } else { 0 };
            self.buffer.inputs.set_rows(start + k);
            for (j, &i) in self.active.iter().enumerate() {
                let row = self.buffer.inputs.row_mut(start + j);
                agent.policy.write_input(&self.obs[i], self.z.row(i), row);
            }
            let inputs = self.buffer.inputs.rows_view(start, k);
            agent.policy.forward(inputs, &mut cache.policy);
            if record {
                self.tape.record(&agent.policy, inputs, &cache.policy);
            }
            let out = agent.policy.logits(&cache.policy);
            let mut still = 0;
            for j in 0..k {
                let i = self.active[j];
                let a = agent.policy.act(out.row(j), mode, &mut self.rngs[i]);
                let step = self.envs[i].step(a);
                if record {
                    let lp = agent.policy.log_prob(out.row(j), a);
                    let (t, r) = (self.lengths[i], step.reward);
                    self.buffer
                        .push(i, t, a, lp, r, step.terminated, step.truncated);
                }
                if every > 0 {
                    // Overwrite the oldest transition of the window: it becomes the newest.
                    let start = &mut self.window_start[i];
                    self.windows[i * steps + *start] = Transition {
                        state: self.obs[i],
                        action: a,
                        next_state: step.obs,
                    };
                    *start = (*start + 1) % steps;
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
            t += 1;
        }
        total
    }

    /// RL²'s episodes proper: each from a fresh reset, its GRU state carried over from the
    /// probe (`z`, whatever an ablation made it), one GRU step per environment step on
    /// `[s_t, onehot(a_{t−1}), r_{t−1}, reset_t]` (at `t = 0`: the probe's last action and
    /// reward, reset 1), actions from the head's logits. Needs
    /// [`EpisodeBatch::collect_probes`] and [`EpisodeBatch::encode`] first.
    fn run_rl2(
        &mut self,
        net: &Rl2Net,
        cache: &mut Rl2Cache,
        mode: ActionMode,
        record: bool,
    ) -> usize {
        let n = self.len();
        assert_eq!(self.z.rows(), n, "one context per episode");
        assert_eq!(
            self.z.cols(),
            net.hidden(),
            "RL²'s context is its GRU state"
        );
        assert!(self.probes.len() >= n, "RL² starts from the probes");
        self.start_episodes(RL2_INPUT);
        self.prev_action.clear();
        self.prev_reward.clear();
        for i in 0..n {
            self.prev_action
                .push(rl2::last_probe_action(&self.probes[i]));
            self.prev_reward.push(rl2::PROBE_REWARD);
        }
        // The state after the probe is carried across the probe → episode reset.
        self.h.copy_from(&self.z);
        let mut total = 0;
        let mut t = 0;
        while !self.active.is_empty() && !self.stopped() {
            let k = self.active.len();
            let start = if record { self.buffer.inputs.rows() } else { 0 };
            self.buffer.inputs.set_rows(start + k);
            for (j, &i) in self.active.iter().enumerate() {
                let prev = Some((self.prev_action[i], self.prev_reward[i]));
                let row = self.buffer.inputs.row_mut(start + j);
                rl2::write_step_input(&self.obs[i], prev, t == 0, row);
            }
            let x = self.buffer.inputs.rows_view(start, k);
            net.step(x, self.h.rows_view(0, k), cache);
            let logits = cache.logits();
            let mut still = 0;
            for j in 0..k {
                let i = self.active[j];
                let a = choose(logits.row(j), mode, &mut self.rngs[i]);
                let step = self.envs[i].step(Act::Discrete(a));
                if record {
                    let lp = log_prob(logits.row(j), a);
                    let (ts, r) = (self.lengths[i], step.reward);
                    self.buffer.push(
                        i,
                        ts,
                        Act::Discrete(a),
                        lp,
                        r,
                        step.terminated,
                        step.truncated,
                    );
                }
                self.prev_action[i] = a;
                self.prev_reward[i] = step.reward;
                self.returns[i] += step.reward;
                self.lengths[i] += 1;
                self.obs[i] = step.obs;
                if !(step.terminated || step.truncated) {
                    // Compact the states with the active list (row `still` ≤ `j`).
                    self.h.row_mut(still).copy_from_slice(cache.step.h.row(j));
                    self.active[still] = i;
                    still += 1;
                }
            }
            self.active.truncate(still);
            total += k;
            t += 1;
        }
        total
    }

    /// `z = encoder(window)` (a posterior's mean) for every active episode, in one pass; the
    /// window oldest transition first, each in the probe's layout.
    fn reencode(&mut self, agent: &Agent, cache: &mut AgentCache) {
        let layout = agent
            .probe_layout()
            .expect("a learned context reads probe features");
        let kind = agent.kind();
        let (steps, per) = (agent.probe_steps(), layout.per_step(kind));
        self.window_features
            .set_shape(self.active.len(), Probe::feature_len(steps, layout, kind));
        for (j, &i) in self.active.iter().enumerate() {
            let ring = &self.windows[i * steps..(i + 1) * steps];
            let start = self.window_start[i];
            let row = self.window_features.row_mut(j);
            for (s, chunk) in row.chunks_exact_mut(per).enumerate() {
                ring[(start + s) % steps].write_features(kind, layout, chunk);
            }
        }
        let z = agent.encode(&self.window_features, None, &mut cache.encoder);
        for (j, &i) in self.active.iter().enumerate() {
            self.z.row_mut(i).copy_from_slice(z.row(j));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::OBS_DIM;
    use crate::env::{Action, CartPoleParams};
    use crate::rng::{derive, Purpose};

    fn agent() -> Agent {
        let mut cfg = crate::config::Config::from_json(
            r#"{"train_variants": [{"name": "a"}],
                "agent": {"encoder_hidden": [6], "policy_hidden": [6]}}"#,
        )
        .unwrap();
        cfg.train.policy_head_init = 1.0;
        Agent::new(&cfg, 0)
    }

    #[test]
    fn zero_context_probe_acts_with_the_policy() {
        let mut agent = agent();
        let last = agent.policy.net.layers.len() - 1;
        agent.policy.net.layers[last].b = vec![-50.0, 50.0]; // always push right
        let mut batch = EpisodeBatch::default();
        let p = CartPoleParams::default();
        batch
            .reset([(p.into(), derive(1, Purpose::Eval, 0, 0))])
            .unwrap();
        let mut cache = agent.new_cache();
        let steps = batch.collect_probes(&agent, ProbePolicy::ZeroContext, &mut cache);
        assert_eq!(steps, 15);
        let probe = &batch.probes[0];
        assert!(probe
            .transitions()
            .iter()
            .all(|t| t.action == Act::Discrete(Action::Right.index())));
        // The random probe policy mixes actions.
        batch
            .reset([(p.into(), derive(1, Purpose::Eval, 0, 0))])
            .unwrap();
        batch.collect_probes(&agent, ProbePolicy::Random, &mut cache);
        let rights = batch.probes[0]
            .transitions()
            .iter()
            .filter(|t| t.action == Act::Discrete(1))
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
        let mut agent = Agent::new(&cfg, 0);
        let p = CartPoleParams::default();
        let mut cache = agent.new_cache();
        let probes = |agent: &Agent, cache: &mut AgentCache| {
            let mut batch = EpisodeBatch::default();
            batch
                .reset((0..3).map(|i| (p.into(), derive(1, Purpose::Eval, 0, i))))
                .unwrap();
            assert_eq!(batch.collect_probes(agent, ProbePolicy::Learned, cache), 45);
            batch.probe_features.clone()
        };
        let first = probes(&agent, &mut cache);
        assert_eq!(first, probes(&agent, &mut cache));
        // The network, not the random probe, chose those actions (same generators).
        let mut random = EpisodeBatch::default();
        random
            .reset((0..3).map(|i| (p.into(), derive(1, Purpose::Eval, 0, i))))
            .unwrap();
        random.collect_probes(&agent, ProbePolicy::Random, &mut cache);
        assert_ne!(first, random.probe_features);
        let net = &mut agent.probe.as_mut().unwrap().net;
        let last = net.layers.len() - 1;
        net.layers[last].b = vec![-50.0, 50.0]; // always push right
        let pushed = probes(&agent, &mut cache);
        assert!((0..3).all(|e| pushed.row(e).chunks(9).all(|c| c[4] == 1.0)));
    }

    fn agent_with(encoder: &str, layout: &str) -> Agent {
        let mut cfg = crate::config::Config::from_json(&format!(
            r#"{{"train_variants": [{{"name": "a"}}],
                "agent": {{"encoder": "{encoder}", "probe_features": "{layout}",
                          "probe_steps": 5, "z_squash": "tanh",
                          "encoder_hidden": [6], "policy_hidden": [6]}}}}"#
        ))
        .unwrap();
        cfg.train.policy_head_init = 1.0;
        cfg.agent.encoder_head_init = 1.0;
        Agent::new(&cfg, 0)
    }

    /// A batch of `n` episodes of the default CartPole with their probes collected and
    /// encoded, and a copy of their environments and generators as they were before `run`.
    fn probed(
        agent: &Agent,
        n: usize,
        cache: &mut AgentCache,
    ) -> (EpisodeBatch, Vec<(World, Rng)>) {
        let mut b = EpisodeBatch::default();
        let p = CartPoleParams::default();
        b.reset((0..n).map(|i| (p.into(), derive(3, Purpose::Eval, 0, i as u64))))
            .unwrap();
        b.collect_probes(agent, ProbePolicy::Random, cache);
        b.encode(agent, cache);
        let before = b.envs.iter().cloned().zip(b.rngs.iter().cloned()).collect();
        (b, before)
    }

    /// The `z` every recorded step of episode `e` acted on, in time order.
    fn contexts_used(b: &EpisodeBatch, e: usize) -> Vec<Vec<f64>> {
        b.buffer
            .episode_rows(e)
            .into_iter()
            .map(|r| b.buffer.inputs.row(r)[OBS_DIM..].to_vec())
            .collect()
    }

    /// With `reencode_every` K, the z acting at step t is the probe's for t < K and, from every
    /// positive multiple of K on, the encoder's output for the last `probe_steps` transitions
    /// of probe and episode — rebuilt here by replaying the recorded actions in a copy of the
    /// environment: every encoder, both layouts (a PEARL encoder: its posterior mean).
    #[test]
    fn reencoding_uses_the_episodes_most_recent_transitions() {
        let every = 3;
        for (encoder, layout) in [
            ("flat", "plain"),
            ("set", "signed"),
            ("pearl", "plain"),
            ("gru", "signed"),
        ] {
            let agent = agent_with(encoder, layout);
            let layout = agent.probe_layout().unwrap();
            let steps = agent.probe_steps();
            let mut cache = agent.new_cache();
            let (mut b, before) = probed(&agent, 4, &mut cache);
            let z0 = b.z.clone();
            b.run_reencoding(&agent, &mut cache, ActionMode::Sample, true, every);
            let longest = b.lengths.iter().max().copied().unwrap();
            assert!(
                longest > 3 * every,
                "{encoder}: episodes too short ({longest})"
            );
            let mut changed = false;
            for (e, (env, rng)) in before.into_iter().enumerate() {
                // Replay: the episode's transitions from its own reset and recorded actions.
                let (mut env, mut rng) = (env, rng);
                let mut state = env.reset(&mut rng);
                let mut transitions = b.probes[e].transitions().to_vec();
                for r in b.buffer.episode_rows(e) {
                    let action = b.buffer.act(r);
                    let next = env.step(action).obs;
                    transitions.push(Transition {
                        state,
                        action,
                        next_state: next,
                    });
                    state = next;
                }
                let used = contexts_used(&b, e);
                let mut want = z0.row(e).to_vec();
                for (t, z) in used.iter().enumerate() {
                    if t > 0 && t % every == 0 {
                        let end = steps + t; // the probe's transitions, then the episode's
                        let window = &transitions[end - steps..end];
                        let kind = crate::env::EnvKind::CartPole;
                        let mut x = Mat::zeros(1, Probe::feature_len(steps, layout, kind));
                        for (tr, chunk) in window
                            .iter()
                            .zip(x.row_mut(0).chunks_exact_mut(layout.per_step(kind)))
                        {
                            tr.write_features(kind, layout, chunk);
                        }
                        want = agent.encode(&x, None, &mut cache.encoder).row(0).to_vec();
                        changed |= want.as_slice() != z0.row(e);
                    }
                    for (u, w) in z.iter().zip(&want) {
                        assert!(
                            (u - w).abs() < 1e-12,
                            "{encoder}: episode {e}, step {t}: {u} vs {w}"
                        );
                    }
                }
            }
            assert!(changed, "{encoder}: re-encoding never changed z");
        }
    }

    /// K = 0 runs exactly as `run` does, with z fixed for the whole episode; a K no episode
    /// reaches re-encodes nothing.
    #[test]
    fn no_reencoding_leaves_z_fixed() {
        let agent = agent_with("set", "signed");
        let mut cache = agent.new_cache();
        let (mut plain, _) = probed(&agent, 4, &mut cache);
        plain.run(&agent, &mut cache, ActionMode::Sample, true);
        for e in 0..4 {
            assert!(contexts_used(&plain, e).iter().all(|z| z == plain.z.row(e)));
        }
        for every in [0, 10_000] {
            let (mut b, _) = probed(&agent, 4, &mut cache);
            b.run_reencoding(&agent, &mut cache, ActionMode::Sample, true, every);
            assert_eq!(b.returns, plain.returns, "K = {every}");
            assert_eq!(b.buffer.inputs, plain.buffer.inputs, "K = {every}");
            assert_eq!(b.buffer.actions, plain.buffer.actions, "K = {every}");
        }
    }

    #[test]
    fn lockstep_episodes_match_their_own_generators() {
        // An episode's return does not depend on which other episodes share its batch.
        let agent = agent();
        let mut cache = agent.new_cache();
        let p = CartPoleParams::default();
        let run = |n: usize, cache: &mut AgentCache| {
            let mut b = EpisodeBatch::default();
            b.reset((0..n).map(|i| (p.into(), derive(2, Purpose::Eval, 0, i as u64))))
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
