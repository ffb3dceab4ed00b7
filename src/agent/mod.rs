//! The agent: a context encoder ([`encoder`], probe → `z`), a policy on the state and `z`
//! ([`policy`]), the action sampler ([`sampler`]) and, with `agent.probe_policy = "learned"`,
//! a probe network of its own ([`probe_policy`]). Each method owns exactly its networks
//! ([`Nets`]): MAML a context-free policy, RL² one recurrent network over probe and episode
//! ([`rl2`]), FLAP an adapter, a shared body and one output layer per variant ([`flap`]).
//!
//! By construction the agent never sees a variant's parameters: its inputs are probe features
//! ([`crate::data::probe`]) and observations, nothing else.

pub mod encoder;
pub mod flap;
pub mod policy;
pub mod posterior;
pub mod probe_policy;
pub mod rl2;
pub mod sampler;

pub use encoder::{Encoder, EncoderCache, EncoderNet};
pub use flap::FlapNets;
pub use policy::{Policy, PolicyCache, PolicyTape, NUM_ACTIONS, OBS_DIM};
pub use probe_policy::{ProbeCache, ProbeNet};
pub use rl2::{Rl2Cache, Rl2Net};
pub use sampler::{choose, ActionMode};

use crate::config::{Config, ContextKind, EncoderKind, InnerLoop, Method};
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

/// The networks of one method: exactly what it trains and what its checkpoint stores.
#[derive(Debug, Clone, PartialEq)]
pub enum Nets {
    /// The context method and its two bounds (`agent.context` = learned | oracle | none).
    Context(ContextNets),
    /// First-order MAML (`agent.method = "maml"`): a context-free policy and its inner loop.
    Maml(MamlNets),
    /// RL² (`agent.method = "rl2"`): one GRU over probe and episode, and its head.
    Rl2(Rl2Net),
    /// FLAP (`agent.method = "flap"`): the adapter, the shared body, one head per variant.
    Flap(FlapNets),
}

/// The context method's networks.
#[derive(Debug, Clone, PartialEq)]
pub struct ContextNets {
    /// The encoder of a learned or oracle context; `None` for the context-free bound, whose
    /// `z` is 0 (nothing to encode, train or store, so no encoder setting can move it).
    pub encoder: Option<Encoder>,
    /// The policy on `(s, z)`.
    pub policy: Policy,
    /// The learned probe policy's network (`agent.probe_policy = "learned"` only).
    pub probe: Option<ProbeNet>,
}

/// MAML's networks: one policy (on `(s, z = 0)`, the context method's shape) and the inner
/// loop evaluation runs before scoring.
#[derive(Debug, Clone, PartialEq)]
pub struct MamlNets {
    pub policy: Policy,
    pub inner: InnerLoop,
}

/// A method's networks ([`Nets`]) with what every method shares: the encoder's input, the
/// probe's length, the environment.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub nets: Nets,
    input: EncoderInput,
    probe_steps: usize,
    /// Width of `z` the policy reads (RL²: its GRU state's).
    latent_dim: usize,
    /// The environment the agent acts in (`env.kind`): its observation width and action space.
    kind: EnvKind,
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
        let input = match a.context {
            ContextKind::Oracle if a.method == Method::Context => EncoderInput::Oracle(
                HiddenParams::new(config.hidden_params(), &config.training_points()),
            ),
            _ => EncoderInput::Probe(a.probe_features),
        };
        let policy = |rng: &mut Rng| {
            Policy::new(
                env,
                a.latent_dim,
                &a.policy_hidden,
                a.activation,
                config.train.policy_head_init,
                a.conditioning,
                a.film_gain,
                rng,
            )
        };
        // An encoder of `kind` over `width`-number rows of `steps` transitions.
        let encoder = |kind, width, steps| {
            Encoder::new(
                kind,
                width,
                steps,
                &a.encoder_hidden,
                a.latent_dim,
                a.encoder_activation.unwrap_or(a.activation),
                a.encoder_head_init,
                a.z_squash,
                &mut init_stream(seed, "encoder"),
            )
        };
        let (nets, latent_dim) = match a.method {
            Method::Rl2 => {
                let hidden = a.rl2_width().expect("an RL² config has a GRU width");
                let net = Rl2Net::new(
                    env,
                    hidden,
                    &a.policy_hidden,
                    a.activation,
                    config.train.policy_head_init,
                    &mut init_stream(seed, "rl2"),
                );
                (Nets::Rl2(net), hidden)
            }
            Method::Maml => {
                let nets = MamlNets {
                    policy: policy(&mut init_stream(seed, "policy")),
                    inner: config.train.inner_loop(),
                };
                (Nets::Maml(nets), a.latent_dim)
            }
            Method::Flap => {
                let EncoderInput::Probe(layout) = input else {
                    unreachable!("FLAP's adapter reads the probe (validated)")
                };
                let width = Probe::feature_len(a.probe_steps, layout, env);
                let adapter = encoder(EncoderKind::Set, width, a.probe_steps);
                let nets = FlapNets::new(
                    adapter,
                    policy(&mut init_stream(seed, "policy")),
                    config.train_variants.len(),
                    config.train.policy_head_init,
                    &mut init_stream(seed, "flap-heads"),
                );
                (Nets::Flap(nets), a.latent_dim)
            }
            Method::Context => {
                let encoder = (a.context != ContextKind::None).then(|| {
                    let (width, steps, kind) = match &input {
                        EncoderInput::Probe(layout) => (
                            Probe::feature_len(a.probe_steps, *layout, env),
                            a.probe_steps,
                            a.encoder,
                        ),
                        // The oracle's few numbers go through a flat MLP, whatever
                        // `agent.encoder` says.
                        EncoderInput::Oracle(h) => (h.len(), 1, EncoderKind::Flat),
                    };
                    encoder(kind, width, steps)
                });
                let probe = a.probe_widths().map(|hidden| {
                    ProbeNet::new(
                        env,
                        a.probe_steps,
                        hidden,
                        a.activation,
                        config.train.policy_head_init,
                        &mut init_stream(seed, "probe"),
                    )
                });
                let nets = ContextNets {
                    encoder,
                    policy: policy(&mut init_stream(seed, "policy")),
                    probe,
                };
                (Nets::Context(nets), a.latent_dim)
            }
        };
        Agent {
            nets,
            input,
            probe_steps: a.probe_steps,
            latent_dim,
            kind: env,
        }
    }

    /// The environment the agent acts in.
    pub fn kind(&self) -> EnvKind {
        self.kind
    }

    /// RL²'s network (`agent.method = "rl2"`).
    pub fn rl2(&self) -> Option<&Rl2Net> {
        match &self.nets {
            Nets::Rl2(net) => Some(net),
            _ => None,
        }
    }

    /// [`Agent::rl2`], mutable.
    pub fn rl2_mut(&mut self) -> Option<&mut Rl2Net> {
        match &mut self.nets {
            Nets::Rl2(net) => Some(net),
            _ => None,
        }
    }

    /// FLAP's networks (`agent.method = "flap"`).
    pub fn flap(&self) -> Option<&FlapNets> {
        match &self.nets {
            Nets::Flap(f) => Some(f),
            _ => None,
        }
    }

    /// [`Agent::flap`], mutable.
    pub fn flap_mut(&mut self) -> Option<&mut FlapNets> {
        match &mut self.nets {
            Nets::Flap(f) => Some(f),
            _ => None,
        }
    }

    /// Whether this is RL² (`agent.method = "rl2"`).
    pub fn is_rl2(&self) -> bool {
        self.rl2().is_some()
    }

    /// The policy on `(s, z)` of the context method and of MAML.
    ///
    /// # Panics
    /// For RL², whose head reads its GRU's state: its callers branch on [`Agent::rl2`] first.
    pub fn policy(&self) -> &Policy {
        match &self.nets {
            Nets::Context(c) => &c.policy,
            Nets::Maml(m) => &m.policy,
            Nets::Flap(f) => &f.policy,
            Nets::Rl2(_) => panic!("RL² has no policy on (s, z); branch on Agent::rl2 first"),
        }
    }

    /// [`Agent::policy`], mutable.
    pub fn policy_mut(&mut self) -> &mut Policy {
        match &mut self.nets {
            Nets::Context(c) => &mut c.policy,
            Nets::Maml(m) => &mut m.policy,
            Nets::Flap(f) => &mut f.policy,
            Nets::Rl2(_) => panic!("RL² has no policy on (s, z); branch on Agent::rl2 first"),
        }
    }

    /// The context encoder: a learned or oracle context's, or FLAP's adapter; `None` for the
    /// context-free bound, MAML and RL².
    pub fn encoder(&self) -> Option<&Encoder> {
        match &self.nets {
            Nets::Context(c) => c.encoder.as_ref(),
            Nets::Flap(f) => Some(&f.adapter),
            _ => None,
        }
    }

    /// [`Agent::encoder`], mutable.
    pub fn encoder_mut(&mut self) -> Option<&mut Encoder> {
        match &mut self.nets {
            Nets::Context(c) => c.encoder.as_mut(),
            Nets::Flap(f) => Some(&mut f.adapter),
            _ => None,
        }
    }

    /// The learned probe policy's network (`agent.probe_policy = "learned"`).
    pub fn probe_net(&self) -> Option<&ProbeNet> {
        match &self.nets {
            Nets::Context(c) => c.probe.as_ref(),
            _ => None,
        }
    }

    /// [`Agent::probe_net`], mutable.
    pub fn probe_net_mut(&mut self) -> Option<&mut ProbeNet> {
        match &mut self.nets {
            Nets::Context(c) => c.probe.as_mut(),
            _ => None,
        }
    }

    /// MAML's inner loop, run before scoring (`None`: no gradient step at evaluation).
    pub fn adaptation(&self) -> Option<InnerLoop> {
        match &self.nets {
            Nets::Maml(m) => Some(m.inner),
            _ => None,
        }
    }

    /// Whether the encoder is probabilistic (PEARL's), so training samples `z`.
    pub fn is_probabilistic(&self) -> bool {
        self.encoder().is_some_and(|e| e.is_probabilistic())
    }

    /// Whether the context reads any number of transitions (set, PEARL, GRU, RL²'s GRU, and
    /// the context-free bound, whose `z` is 0 whatever the probe).
    pub fn any_length(&self) -> bool {
        match &self.nets {
            Nets::Rl2(_) => true,
            Nets::Maml(_) => false,
            Nets::Flap(f) => f.adapter.any_length(),
            Nets::Context(c) => c.encoder.as_ref().is_none_or(|e| e.any_length()),
        }
    }

    /// True for a context-free agent (`agent.context = "none"`, and MAML): `z` ≡ 0.
    pub fn context_free(&self) -> bool {
        self.context() == ContextKind::None
    }

    /// Where the policy's context comes from.
    pub fn context(&self) -> ContextKind {
        match &self.nets {
            Nets::Rl2(_) | Nets::Flap(_) => ContextKind::Learned,
            Nets::Maml(_) => ContextKind::None,
            Nets::Context(c) => match (&c.encoder, &self.input) {
                (None, _) => ContextKind::None,
                (Some(_), EncoderInput::Oracle(_)) => ContextKind::Oracle,
                (Some(_), EncoderInput::Probe(_)) => ContextKind::Learned,
            },
        }
    }

    pub fn probe_steps(&self) -> usize {
        self.probe_steps
    }

    /// Size of the context: `z`, or RL²'s GRU state.
    pub fn latent_dim(&self) -> usize {
        self.latent_dim
    }

    /// The same agent reading `steps`-transition probes, for a context that reads any number
    /// of transitions ([`Agent::any_length`]); `None` for the flat MLP, the oracle and MAML,
    /// whose input is fixed.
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
            return self.probe_steps * rl2::input_width(self.kind);
        }
        match &self.input {
            EncoderInput::Probe(layout) => Probe::feature_len(self.probe_steps, *layout, self.kind),
            EncoderInput::Oracle(h) => h.len(),
        }
    }

    pub fn activation(&self) -> Activation {
        match &self.nets {
            Nets::Rl2(net) => net.head.activation,
            _ => self.policy().net.activation,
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

    /// Contexts `(B, latent_dim)` for a batch of encoder inputs `(B, feature_width)`; all zero
    /// for a context-free agent. `noise` is a probabilistic encoder's ε (`None`: the
    /// posterior mean; deterministic encoders ignore it).
    pub fn encode<'c>(
        &self,
        inputs: &Mat,
        noise: Option<&Mat>,
        cache: &'c mut EncoderCache,
    ) -> &'c Mat {
        if let Nets::Rl2(net) = &self.nets {
            // RL²'s context: the GRU state after the probe (no noise, never context-free).
            return net.encode(inputs, cache.gru_mut());
        }
        let Some(encoder) = self.encoder() else {
            cache.zero.set_shape(inputs.rows(), self.latent_dim);
            cache.zero.fill(0.0);
            return &cache.zero;
        };
        if encoder.any_length() {
            assert_eq!(inputs.cols() % encoder.per_step(), 0, "whole transitions");
        } else {
            assert_eq!(inputs.cols(), encoder.input_width(), "encoder input width");
        }
        encoder.forward(inputs, noise, cache)
    }

    /// The posterior `(μ, σ)` behind the last [`Agent::encode`] of a probabilistic encoder;
    /// `None` for a deterministic one and for a context-free agent (its z is 0).
    pub fn posterior<'c>(&self, cache: &'c EncoderCache) -> Option<(&'c Mat, &'c Mat)> {
        self.encoder()?.posterior(cache)
    }

    /// Every network, by name, in parameter order (what a checkpoint stores).
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        match &self.nets {
            Nets::Rl2(net) => net.networks(),
            Nets::Maml(m) => m.policy.networks(),
            Nets::Flap(f) => f.networks(),
            Nets::Context(c) => {
                let mut nets = c.encoder.as_ref().map_or(vec![], |e| e.networks());
                nets.extend(c.policy.networks());
                nets.extend(c.probe.iter().map(|p| ("probe-policy", &p.net)));
                nets
            }
        }
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        match &mut self.nets {
            Nets::Rl2(net) => net.networks_mut(),
            Nets::Maml(m) => m.policy.networks_mut(),
            Nets::Flap(f) => f.networks_mut(),
            Nets::Context(c) => {
                let mut nets = c.encoder.as_mut().map_or(vec![], |e| e.networks_mut());
                nets.extend(c.policy.networks_mut());
                nets.extend(c.probe.iter_mut().map(|p| ("probe-policy", &mut p.net)));
                nets
            }
        }
    }
}

impl Params for Agent {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        match &mut self.nets {
            Nets::Rl2(net) => net.visit_mut(f),
            Nets::Maml(m) => m.policy.visit_mut(f),
            Nets::Flap(flap) => flap.visit_mut(f),
            Nets::Context(c) => {
                if let Some(e) = &mut c.encoder {
                    e.visit_mut(f);
                }
                c.policy.visit_mut(f);
                if let Some(p) = &mut c.probe {
                    p.visit_mut(f);
                }
            }
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        match &self.nets {
            Nets::Rl2(net) => net.visit(f),
            Nets::Maml(m) => m.policy.visit(f),
            Nets::Flap(flap) => flap.visit(f),
            Nets::Context(c) => {
                if let Some(e) = &c.encoder {
                    e.visit(f);
                }
                c.policy.visit(f);
                if let Some(p) = &c.probe {
                    p.visit(f);
                }
            }
        }
    }
}
