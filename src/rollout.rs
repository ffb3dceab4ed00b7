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

use crate::agent::{choose, ActionMode, Agent, AgentCache, PolicyTape, ProbeNet};
use crate::config::ContextKind;
use crate::config::ProbePolicy;
use crate::data::{Buffer, Probe, Transition, RECORD_LAYOUT};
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
    /// `(B, probe_steps · per_step)` the probes' transitions in [`RECORD_LAYOUT`] (the plain
    /// layout and the reward, for the context objectives and the learned probe policy).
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
    /// When `Some` (one list per episode), every transition of the episode proper is appended
    /// to its episode's list, across runs until the caller takes them: the evidence a
    /// multi-episode evaluation rebuilds its context from ([`crate::eval::episodes`]), and in
    /// SAC training with recent contexts the tasks' transitions (the trainer clears the lists
    /// before every rollout).
    pub history: Option<Vec<Vec<Transition>>>,
    /// RL² only: whether a run is one episode after its probe or part of a trial of several
    /// episodes ([`Rl2Sequence`]).
    pub rl2_sequence: Rl2Sequence,
    obs: Vec<crate::env::Obs>,
    active: Vec<usize>,
    /// Re-encoding's windows of recent transitions ([`EpisodeBatch::run_reencoding`]).
    windows: Windows,
    /// RL²'s recurrent state ([`EpisodeBatch::run`] for RL²).
    rl2: Rl2State,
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
        let (steps, kind) = (agent.probe_steps(), agent.kind());
        self.features.set_shape(n, agent.feature_width());
        self.probe_features
            .set_shape(n, Probe::feature_len(steps, RECORD_LAYOUT, kind));
        if self.probes.first().is_some_and(|p| p.steps() != steps) {
            self.probes.clear();
        }
        self.probes.resize_with(n, || Probe::new(steps));
        let zero_z = vec![0.0; agent.latent_dim()];
        let mut row = Mat::zeros(1, agent.kind().obs_dim() + agent.latent_dim());
        let mut probe_row = Mat::zeros(
            usize::from(probe_policy == ProbePolicy::Learned),
            ProbeNet::input_width(agent.kind()),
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
                    agent.policy().write_input(obs, &zero_z, row.row_mut(0));
                    let out = agent.policy().forward(row.view(), &mut cache.policy);
                    agent.policy().act(out.row(0), ActionMode::Sample, rng)
                }),
                // Sampled from the probe network with the episode's (or trial's) own generator,
                // in training and evaluation alike: trials stay reproducible and paired.
                ProbePolicy::Learned => {
                    let net = agent
                        .probe_net()
                        .expect("a learned probe policy has a network");
                    let mut t = 0;
                    probe.collect(env, rng, |obs, rng| {
                        ProbeNet::write_input(kind, obs, t, steps, probe_row.row_mut(0));
                        t += 1;
                        let logits = net.forward(&probe_row, &mut cache.probe.mlp);
                        Act::Discrete(choose(logits.row(0), ActionMode::Sample, rng))
                    })
                }
            }
            agent.write_input(probe, &env.params(), self.features.row_mut(i));
            probe.write_features(RECORD_LAYOUT, self.probe_features.row_mut(i));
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
        if !agent.is_probabilistic() {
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
        let action_dim = self.envs.first().map_or(1, |e| e.kind().action_dim());
        self.buffer.clear(cols, action_dim);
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
        if let Some(net) = agent.rl2() {
            assert_eq!(every, 0, "RL² is never re-encoded");
            return self.run_rl2(net, &mut cache.rl2, mode, record);
        }
        let n = self.len();
        assert_eq!(self.z.rows(), n, "one context per episode");
        let obs_dim = agent.kind().obs_dim();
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
            self.windows.start(&self.probes[..n]);
        }
        if record {
            self.tape.start(agent.policy());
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
                agent.policy().write_input(&self.obs[i], self.z.row(i), row);
            }
            let inputs = self.buffer.inputs.rows_view(start, k);
            agent.policy().forward(inputs, &mut cache.policy);
            if record {
                self.tape.record(agent.policy(), inputs, &cache.policy);
            }
            let out = agent.policy().logits(&cache.policy);
            let mut still = 0;
            for j in 0..k {
                let i = self.active[j];
                let a = agent.policy().act(out.row(j), mode, &mut self.rngs[i]);
                let step = self.envs[i].step(a);
                if record {
                    let lp = agent.policy().log_prob(out.row(j), a);
                    let (t, r) = (self.lengths[i], step.reward);
                    self.buffer
                        .push(i, t, a, lp, r, step.terminated, step.truncated);
                }
                let transition = Transition {
                    state: self.obs[i],
                    action: a,
                    next_state: step.obs,
                    reward: step.reward,
                };
                if every > 0 {
                    // Overwrite the oldest transition of the window: it becomes the newest.
                    self.windows.push(i, steps, transition);
                }
                if let Some(history) = &mut self.history {
                    history[i].push(transition);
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
}

mod rl2_steps;
mod windows;

pub use rl2_steps::Rl2Sequence;
use rl2_steps::Rl2State;
use windows::Windows;

#[cfg(test)]
mod tests;
