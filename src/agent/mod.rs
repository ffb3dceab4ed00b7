//! The agent: a context encoder ([`encoder`], probe → `z`), a policy on the state and `z`
//! ([`policy`]), the action sampler ([`sampler`]) and, with `agent.probe_policy = "learned"`,
//! a probe network of its own ([`probe_policy`]). With `agent.method = "rl2"` the agent is
//! instead one recurrent network over probe and episode ([`rl2`]).
//!
//! By construction the agent never sees a variant's parameters: its inputs are probe features
//! ([`crate::data::probe`]) and observations, nothing else.

pub mod encoder;
pub mod policy;
pub mod posterior;
pub mod probe_policy;
pub mod rl2;
pub mod sampler;

pub use encoder::{Encoder, EncoderCache, EncoderNet};
pub use policy::{Policy, PolicyCache, PolicyTape, NUM_ACTIONS, OBS_DIM};
pub use probe_policy::{ProbeCache, ProbeNet};
pub use rl2::{Rl2Cache, Rl2Net};
pub use sampler::{choose, ActionMode};

use crate::config::{Conditioning, Config, ContextKind, EncoderKind, InnerLoop, Method, Squash};
use crate::data::{HiddenParams, Probe, ProbeLayout};
use crate::env::{EnvKind, EnvParams};
use crate::nn::{Activation, Mat, Mlp, Params};
use crate::rng::{init_stream, Rng};

/// What the encoder reads of an episode.
#[derive(Debug, Clone)]
pub enum EncoderInput {
    /// The probe's transitions (the method).
    Probe(ProbeLayout),
    /// The variant's hidden parameters, standardised over the training variants (the oracle:
    /// only for an upper bound, never a deployable agent).
    Oracle(HiddenParams),
}

impl PartialEq for EncoderInput {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (EncoderInput::Probe(a), EncoderInput::Probe(b)) => a == b,
            (EncoderInput::Oracle(a), EncoderInput::Oracle(b)) => {
                let names = |h: &HiddenParams| h.specs.iter().map(|s| s.name()).collect::<Vec<_>>();
                names(a) == names(b) && a.mean == b.mean && a.std == b.std
            }
            _ => false,
        }
    }
}

/// Encoder and policy, trained jointly (and the learned probe network, when there is one);
/// or, for RL², its recurrent network alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    /// For RL²: a one-number placeholder that is never run, stored or trained (its shapes
    /// make any use of it fail loudly).
    pub encoder: Encoder,
    /// For RL²: a placeholder like `encoder`.
    pub policy: Policy,
    /// RL²'s GRU and head (`agent.method = "rl2"` only); then the agent's only parameters.
    pub rl2: Option<Rl2Net>,
    /// The learned probe policy's network (`agent.probe_policy = "learned"` only).
    pub probe: Option<ProbeNet>,
    input: EncoderInput,
    probe_steps: usize,
    context: ContextKind,
    /// The environment the agent acts in (`env.kind`): its observation width and action space.
    kind: EnvKind,
    /// `agent.method = "maml"`: the inner loop evaluation runs before scoring (`None`: the
    /// context method, no gradient step at evaluation).
    pub adaptation: Option<InnerLoop>,
}

/// Forward-pass caches of every network (one per concurrent use).
#[derive(Debug, Clone, Default)]
pub struct AgentCache {
    pub encoder: EncoderCache,
    pub policy: PolicyCache,
    pub probe: ProbeCache,
    pub rl2: Rl2Cache,
}

impl Agent {
    /// Fresh networks for `config` (validated), each from its own initialisation stream of
    /// `seed` ([`init_stream`]: `"encoder"`, `"policy"`, `"probe"`, `"rl2"`), so no network's
    /// settings change another's draws; the last layers start scaled by
    /// `agent.encoder_head_init` and `train.policy_head_init` (the probe's too: it starts near
    /// the uniform random probe).
    pub fn new(config: &Config, seed: u64) -> Agent {
        let a = &config.agent;
        let env = config.kind();
        if let Some(hidden) = a.rl2_width() {
            return Agent::new_rl2(config, hidden, &mut init_stream(seed, "rl2"));
        }
        let input = match a.context {
            ContextKind::Oracle => EncoderInput::Oracle(HiddenParams::new(
                config.hidden_params(),
                &config.training_points(),
            )),
            _ => EncoderInput::Probe(a.probe_features),
        };
        let (width, steps, kind) = match &input {
            EncoderInput::Probe(layout) => (
                Probe::feature_len(a.probe_steps, *layout, env),
                a.probe_steps,
                a.encoder,
            ),
            // The oracle's few numbers go through a flat MLP, whatever `agent.encoder` says.
            EncoderInput::Oracle(h) => (h.len(), 1, EncoderKind::Flat),
        };
        let encoder = Encoder::new(
            kind,
            width,
            steps,
            &a.encoder_hidden,
            a.latent_dim,
            a.encoder_activation.unwrap_or(a.activation),
            a.encoder_head_init,
            a.z_squash,
            &mut init_stream(seed, "encoder"),
        );
        let policy = Policy::new(
            env,
            a.latent_dim,
            &a.policy_hidden,
            a.activation,
            config.train.policy_head_init,
            a.conditioning,
            a.film_gain,
            &mut init_stream(seed, "policy"),
        );
        let probe = a.probe_widths().map(|hidden| {
            ProbeNet::new(
                a.probe_steps,
                hidden,
                a.activation,
                config.train.policy_head_init,
                &mut init_stream(seed, "probe"),
            )
        });
        Agent {
            encoder,
            policy,
            rl2: None,
            probe,
            input,
            probe_steps: a.probe_steps,
            // MAML adapts a context-free policy: z ≡ 0 whatever agent.context says.
            context: match a.method {
                Method::Maml => ContextKind::None,
                Method::Context | Method::Rl2 => a.context,
            },
            adaptation: (a.method == Method::Maml).then(|| config.train.inner_loop()),
            kind: env,
        }
    }

    /// RL²: the GRU and head from `rng`; encoder and policy are one-number placeholders drawn
    /// from a generator of their own, so they change nothing of RL²'s draws.
    fn new_rl2(config: &Config, hidden: usize, rng: &mut Rng) -> Agent {
        let a = &config.agent;
        let net = Rl2Net::new(
            hidden,
            &a.policy_hidden,
            a.activation,
            config.train.policy_head_init,
            rng,
        );
        let mut unused = crate::rng::derive(0, crate::rng::Purpose::Init, 0, 0);
        let encoder = Encoder::new(
            EncoderKind::Flat,
            1,
            1,
            &[],
            1,
            a.activation,
            1.0,
            Squash::None,
            &mut unused,
        );
        let policy = Policy::new(
            EnvKind::CartPole,
            1,
            &[],
            a.activation,
            1.0,
            Conditioning::Concat,
            1.0,
            &mut unused,
        );
        Agent {
            encoder,
            policy,
            rl2: Some(net),
            probe: None,
            input: EncoderInput::Probe(a.probe_features),
            probe_steps: a.probe_steps,
            context: ContextKind::Learned,
            adaptation: None,
            kind: EnvKind::CartPole,
        }
    }

    /// The environment the agent acts in.
    pub fn kind(&self) -> EnvKind {
        self.kind
    }

    /// Whether this is RL² (`agent.method = "rl2"`).
    pub fn is_rl2(&self) -> bool {
        self.rl2.is_some()
    }

    /// Whether the encoder reads any number of transitions (set, PEARL, GRU, and RL²'s GRU).
    pub fn any_length(&self) -> bool {
        self.is_rl2() || self.encoder.any_length()
    }

    /// True for the context-free baseline (`agent.context = "none"`).
    pub fn context_free(&self) -> bool {
        self.context == ContextKind::None
    }

    pub fn context(&self) -> ContextKind {
        self.context
    }

    pub fn probe_steps(&self) -> usize {
        self.probe_steps
    }

    /// Size of the context: `z`, or RL²'s GRU state.
    pub fn latent_dim(&self) -> usize {
        match &self.rl2 {
            Some(net) => net.hidden(),
            None => self.encoder.latent_dim(),
        }
    }

    /// The same agent reading `steps`-transition probes, for an encoder that reads any number
    /// of transitions (set, PEARL, GRU); `None` for the flat MLP and the oracle, whose input
    /// width is fixed.
    pub fn with_probe_steps(&self, steps: usize) -> Option<Agent> {
        let probe = matches!(self.input, EncoderInput::Probe(_));
        (probe && self.any_length() && steps > 0).then(|| Agent {
            probe_steps: steps,
            ..self.clone()
        })
    }

    /// Width of one episode's encoder input as [`Agent::write_input`] writes it.
    pub fn feature_width(&self) -> usize {
        if self.is_rl2() {
            return self.probe_steps * rl2::RL2_INPUT;
        }
        match &self.input {
            EncoderInput::Probe(layout) => Probe::feature_len(self.probe_steps, *layout, self.kind),
            EncoderInput::Oracle(h) => h.len(),
        }
    }

    pub fn activation(&self) -> Activation {
        match &self.rl2 {
            Some(net) => net.head.activation,
            None => self.policy.net.activation,
        }
    }

    pub fn new_cache(&self) -> AgentCache {
        AgentCache::default()
    }

    /// The probe's encoder input layout (`agent.probe_features`); `None` for the oracle, whose
    /// encoder reads parameters.
    pub fn probe_layout(&self) -> Option<ProbeLayout> {
        match &self.input {
            EncoderInput::Probe(layout) => Some(*layout),
            EncoderInput::Oracle(_) => None,
        }
    }

    /// Width of the encoder's input row.
    pub fn input_width(&self) -> usize {
        match &self.rl2 {
            Some(_) => self.feature_width(),
            None => self.encoder.input_width(),
        }
    }

    /// The encoder's input row for an episode with `probe` in a variant of `params`: the probe's
    /// features, or for the oracle the standardised hidden parameters.
    pub fn write_input(&self, probe: &Probe, params: &EnvParams, row: &mut [f64]) {
        if self.is_rl2() {
            return rl2::write_probe_inputs(probe, row);
        }
        match &self.input {
            EncoderInput::Probe(layout) => probe.write_features(*layout, row),
            EncoderInput::Oracle(h) => h.write(params, row),
        }
    }

    /// Contexts `(B, latent_dim)` for a batch of encoder inputs `(B, input_width)`; all zero
    /// for the context-free baseline. `noise` is a probabilistic encoder's ε (`None`: the
    /// posterior mean; deterministic encoders ignore it).
    pub fn encode<'c>(
        &self,
        inputs: &Mat,
        noise: Option<&Mat>,
        cache: &'c mut EncoderCache,
    ) -> &'c Mat {
        if let Some(net) = &self.rl2 {
            // RL²'s context: the GRU state after the probe (no noise, never context-free).
            return net.encode(inputs, cache.gru_mut());
        }
        if self.encoder.any_length() {
            assert_eq!(
                inputs.cols() % self.encoder.per_step(),
                0,
                "whole transitions"
            );
        } else {
            assert_eq!(inputs.cols(), self.input_width(), "encoder input width");
        }
        let z = self.encoder.forward(inputs, noise, cache);
        if self.context_free() {
            z.fill(0.0);
        }
        z
    }

    /// The posterior `(μ, σ)` behind the last [`Agent::encode`] of a probabilistic encoder;
    /// `None` for a deterministic one and for the context-free baseline (its z is 0).
    pub fn posterior<'c>(&self, cache: &'c EncoderCache) -> Option<(&'c Mat, &'c Mat)> {
        if self.context_free() {
            return None;
        }
        self.encoder.posterior(cache)
    }

    /// Every network, by name, in parameter order (what a checkpoint stores).
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        if let Some(net) = &self.rl2 {
            return net.networks();
        }
        let mut nets = self.encoder.networks();
        nets.extend(self.policy.networks());
        nets.extend(self.probe.iter().map(|p| ("probe-policy", &p.net)));
        nets
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        if let Some(net) = &mut self.rl2 {
            return net.networks_mut();
        }
        let mut nets = self.encoder.networks_mut();
        nets.extend(self.policy.networks_mut());
        nets.extend(self.probe.iter_mut().map(|p| ("probe-policy", &mut p.net)));
        nets
    }
}

impl Params for Agent {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        if let Some(net) = &mut self.rl2 {
            return net.visit_mut(f);
        }
        self.encoder.visit_mut(f);
        self.policy.visit_mut(f);
        if let Some(p) = &mut self.probe {
            p.visit_mut(f);
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        if let Some(net) = &self.rl2 {
            return net.visit(f);
        }
        self.encoder.visit(f);
        self.policy.visit(f);
        if let Some(p) = &self.probe {
            p.visit(f);
        }
    }
}
