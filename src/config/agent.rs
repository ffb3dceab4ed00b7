//! `agent`: the probe, the encoder and the policy.

use serde::{Deserialize, Serialize};

use super::check::{at_least_one, at_most, positive};
use super::MAX_PARAMS;
use crate::nn::Activation;

/// How the agent meets a new variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// A probe, one encoder pass for `z`, no gradient step (the method).
    #[default]
    Context,
    /// First-order MAML: a context-free policy (`z` ≡ 0, no probe) meta-trained so that
    /// `train.inner_steps` SGD steps of REINFORCE on `train.inner_episodes` episodes of a
    /// variant adapt it ([`crate::algo::maml`]); evaluation adapts before scoring.
    Maml,
    /// RL² (Duan et al. 2016): one GRU over `[s_t, a_{t−1}, r_{t−1}, reset_t]` from the probe
    /// through the episode, a head on its state gives the logits; its "context" is the state
    /// after the probe ([`crate::agent::rl2`]).
    Rl2,
    /// FLAP (Peng et al. 2021): a shared policy body with one linear output layer per training
    /// variant (`agent.conditioning = "head"`: the layer is `z`), trained by REINFORCE, and an
    /// adapter (the set encoder) trained to regress each variant's layer from its probe; at
    /// evaluation the adapter's prediction, averaged over the probe's transitions, is the
    /// layer ([`crate::agent::FlapNets`]).
    Flap,
}

impl Method {
    /// The config's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Context => "context",
            Method::Maml => "maml",
            Method::Rl2 => "rl2",
            Method::Flap => "flap",
        }
    }
}

fn is_context(m: &Method) -> bool {
    *m == Method::Context
}

/// How the 15 probe actions are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbePolicy {
    /// Uniformly random left/right.
    #[default]
    Random,
    /// The current policy, given an all-zero context.
    ZeroContext,
    /// A probe network of its own (`agent.probe_hidden`), trained by REINFORCE on the return of
    /// the episode that follows (`train.probe_weight`, `train.probe_entropy`).
    Learned,
}

/// The learned probe network's hidden widths when `agent.probe_hidden` is not given.
pub const DEFAULT_PROBE_HIDDEN: [usize; 1] = [16];

/// Where the policy's context comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContextKind {
    /// `z = encoder(probe)`, trained jointly (the method).
    #[default]
    Learned,
    /// `z = 0` always: a context-free baseline trained the same way (the lower bound).
    None,
    /// `z = MLP(the variant's true hidden parameters, standardised over the training
    /// variants)`: RMA's environment-factor encoder, the upper bound. The probe still runs.
    Oracle,
}

impl ContextKind {
    /// The config's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            ContextKind::Learned => "learned",
            ContextKind::None => "none",
            ContextKind::Oracle => "oracle",
        }
    }
}

/// How the probe's transitions become `z`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EncoderKind {
    /// One MLP over the transitions concatenated in order (the paper's).
    #[default]
    Flat,
    /// A per-transition MLP, averaged over the transitions, then a linear head (deep sets):
    /// order-free and shared across transitions.
    Set,
    /// PEARL's probabilistic encoder: a per-transition MLP gives a Gaussian factor per
    /// transition, their product is the posterior over `z`; training samples `z` from it
    /// (reparameterised), evaluation uses its mean. Order-free, any number of transitions.
    Pearl,
    /// A GRU over the transitions in order, then a linear head on its last state: the last
    /// `encoder_hidden` width is the GRU's, the others are layers of an MLP on each
    /// transition before it.
    Gru,
}

/// How `z` enters the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Conditioning {
    /// The policy's input is `concat(state, z)` (the paper's).
    #[default]
    Concat,
    /// The policy sees the state; `z` sets a scale and shift of every hidden pre-activation
    /// (FiLM, residual: `a ⊙ (1 + γ(z)) + β(z)`).
    Film,
    /// The policy sees the state; `z` sets a gain of each output logit, `l ⊙ (1 + γ(z))`
    /// (FiLM of the output layer, scale only).
    FilmOutput,
    /// `z` is the policy's output layer: the last hidden layer's `H` features feed a linear
    /// layer whose `(H + 1) · k` weights and biases are `z` (FLAP's per-task head;
    /// `latent_dim` must be that number).
    Head,
}

/// A squashing of `z`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Squash {
    #[default]
    None,
    /// `z = tanh(u)`: a bounded context.
    Tanh,
}

/// RL²'s GRU width when `agent.rl2_hidden` is not given.
pub const DEFAULT_RL2_HIDDEN: usize = 32;

/// Shape of the encoder and policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// `"context"` (the method), `"rl2"` (the recurrent baseline) or `"maml"` (a context-free
    /// policy adapted by gradient steps). Omitted from a checkpoint's config when `"context"`,
    /// so runs without it keep their bytes.
    #[serde(skip_serializing_if = "is_context")]
    pub method: Method,
    /// RL²'s GRU hidden width (only with `method = "rl2"`; default [`DEFAULT_RL2_HIDDEN`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rl2_hidden: Option<usize>,
    /// Transitions in the probe rollout that starts every episode.
    pub probe_steps: usize,
    /// Size of the context vector `z`.
    pub latent_dim: usize,
    /// Hidden widths of the context encoder.
    pub encoder_hidden: Vec<usize>,
    /// Hidden widths of the policy.
    pub policy_hidden: Vec<usize>,
    /// Hidden-layer nonlinearity of both networks.
    pub activation: Activation,
    /// How probe actions are chosen.
    pub probe_policy: ProbePolicy,
    /// Hidden widths of the learned probe network (only with `probe_policy = "learned"`;
    /// default [`DEFAULT_PROBE_HIDDEN`]). Not written when absent, so configs without a
    /// learned probe serialise as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub probe_hidden: Option<Vec<usize>>,
    /// Scale of the encoder's final-layer initial weights (small: `z` starts near 0 and carries
    /// only what training puts into it).
    pub encoder_head_init: f64,
    /// `"learned"` (the method), `"none"` (`z` ≡ 0) or `"oracle"` (`z` from the true hidden
    /// parameters).
    pub context: ContextKind,
    /// The probe's encoder input layout.
    pub probe_features: crate::data::ProbeLayout,
    /// `"flat"`, `"set"`, `"pearl"` or `"gru"`.
    pub encoder: EncoderKind,
    /// The encoder's nonlinearity (default: `activation`).
    pub encoder_activation: Option<Activation>,
    /// `"none"` or `"tanh"` on `z`.
    pub z_squash: Squash,
    /// `"concat"`, `"film"` or `"film-output"`.
    pub conditioning: Conditioning,
    /// Multiplier of FiLM's coefficients: it scales the generator's initial output and, Adam
    /// being scale-free, acts as a learning-rate multiplier of the generator.
    pub film_gain: f64,
    /// Evaluation only: re-encode `z` from the episode's own most recent `probe_steps`
    /// transitions every this many steps (0: never, `z` from the probe for the whole episode).
    /// Omitted from a checkpoint's config when 0, so runs without it keep their bytes.
    #[serde(skip_serializing_if = "is_zero")]
    pub reencode_every: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            method: Method::Context,
            rl2_hidden: None,
            probe_steps: 15,
            latent_dim: 8,
            encoder_hidden: vec![64, 64],
            policy_hidden: vec![64, 64],
            activation: Activation::Tanh,
            probe_policy: ProbePolicy::Random,
            probe_hidden: None,
            encoder_head_init: 0.1,
            context: ContextKind::Learned,
            probe_features: crate::data::ProbeLayout::Plain,
            encoder: EncoderKind::Flat,
            encoder_activation: None,
            z_squash: Squash::None,
            conditioning: Conditioning::Concat,
            film_gain: 1.0,
            reencode_every: 0,
        }
    }
}

impl AgentConfig {
    /// The learned probe network's hidden widths (`None` unless `probe_policy = "learned"`).
    pub fn probe_widths(&self) -> Option<&[usize]> {
        (self.probe_policy == ProbePolicy::Learned).then(|| {
            self.probe_hidden
                .as_deref()
                .unwrap_or(&DEFAULT_PROBE_HIDDEN)
        })
    }

    /// RL²'s GRU width (`None` unless `method = "rl2"`).
    pub fn rl2_width(&self) -> Option<usize> {
        (self.method == Method::Rl2).then(|| self.rl2_hidden.unwrap_or(DEFAULT_RL2_HIDDEN))
    }

    /// Sizes in range and the networks within [`MAX_PARAMS`].
    pub fn validate(&self) -> std::result::Result<(), String> {
        let a = self;
        // Which fields a method has is checked while parsing (`super::method_fields`).
        if let Some(h) = a.rl2_width() {
            at_least_one("agent.rl2_hidden", h)?;
            at_most("agent.rl2_hidden", h, 4096)?;
        }
        at_least_one("agent.probe_steps", a.probe_steps)?;
        at_most("agent.probe_steps", a.probe_steps, 1000)?;
        at_least_one("agent.latent_dim", a.latent_dim)?;
        at_most("agent.latent_dim", a.latent_dim, 1024)?;
        positive("agent.encoder_head_init", a.encoder_head_init)?;
        positive("agent.film_gain", a.film_gain)?;
        if a.reencode_every > 0 && a.context != ContextKind::Learned {
            return Err(format!(
                "agent.reencode_every: {} re-encodes a learned context from the episode's own \
                 transitions, and agent.context is \"{}\"; set it to 0 or use \"learned\"",
                a.reencode_every,
                a.context.as_str()
            ));
        }
        if a.conditioning == Conditioning::Film && a.policy_hidden.is_empty() {
            return Err("agent.conditioning: \"film\" modulates hidden layers, and \
                        agent.policy_hidden has none; add one or use \"film-output\""
                .into());
        }
        if a.encoder == EncoderKind::Set && a.encoder_hidden.is_empty() {
            return Err(
                "agent.encoder_hidden: a set encoder needs at least one width (the pooled one)"
                    .into(),
            );
        }
        if a.encoder == EncoderKind::Gru && a.encoder_hidden.is_empty() {
            return Err(
                "agent.encoder_hidden: a gru encoder needs at least one width (its hidden one)"
                    .into(),
            );
        }
        if let Some(widths) = &a.probe_hidden {
            if a.probe_policy != ProbePolicy::Learned {
                return Err(format!(
                    "agent.probe_hidden: only the learned probe policy has a network, and \
                     agent.probe_policy is \"{}\"; set agent.probe_policy = \"learned\" or \
                     remove probe_hidden",
                    match a.probe_policy {
                        ProbePolicy::ZeroContext => "zero-context",
                        _ => "random",
                    }
                ));
            }
            if widths.is_empty() {
                return Err("agent.probe_hidden: needs at least one width (e.g. [16])".into());
            }
        }
        let probe_hidden = a.probe_hidden.clone().unwrap_or_default();
        for (path, widths) in [
            ("agent.encoder_hidden", &a.encoder_hidden),
            ("agent.policy_hidden", &a.policy_hidden),
            ("agent.probe_hidden", &probe_hidden),
        ] {
            at_most(&format!("{path} (number of layers)"), widths.len(), 16)?;
            for (i, &w) in widths.iter().enumerate() {
                at_least_one(&format!("{path}[{i}]"), w)?;
                at_most(&format!("{path}[{i}]"), w, 4096)?;
            }
        }
        // An upper bound over the environments: the widest transition, observation and head
        // of any of them.
        let widest = |f: &dyn Fn(crate::env::EnvKind) -> usize| {
            crate::env::EnvKind::ALL
                .into_iter()
                .map(f)
                .max()
                .unwrap_or(0)
        };
        let count = |sizes: Vec<usize>| sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum::<usize>();
        // (PEARL's per-transition network outputs a mean and a variance per dimension.)
        let enc_out = match a.encoder {
            EncoderKind::Pearl => 2 * a.latent_dim,
            _ => a.latent_dim,
        };
        let enc = [
            vec![a.probe_steps * widest(&|k| a.probe_features.per_step(k))],
            a.encoder_hidden.clone(),
            vec![enc_out],
        ]
        .concat();
        let (obs, outputs) = (widest(&|k| k.obs_dim()), widest(&|k| k.action_outputs()));
        let pol = [
            vec![obs + a.latent_dim],
            a.policy_hidden.clone(),
            vec![outputs],
        ]
        .concat();
        // (An upper bound for every encoder and conditioning: FiLM's generator is checked with
        // the policy below.)
        let film = match a.conditioning {
            Conditioning::Concat => 0,
            _ => (a.latent_dim + 1) * (2 * a.policy_hidden.iter().sum::<usize>() + 2),
        };
        // The flat MLP's count bounds the set encoder's; a GRU has its embedding (every width
        // but the last), three gates on [embedded transition, h], then the head.
        let enc = match (a.encoder, a.encoder_hidden.split_last()) {
            (EncoderKind::Gru, Some((&h, layers))) => {
                let per = widest(&|k| a.probe_features.per_step(k));
                let embed = count([&[per][..], layers].concat());
                let x = layers.last().copied().unwrap_or(per);
                embed + 3 * (x + h + 1) * h + (h + 1) * a.latent_dim
            }
            _ => count(enc),
        };
        let probe = a
            .probe_widths()
            .map_or(0, |h| count([&[5][..], h, &[2]].concat()));
        let params = match a.rl2_width() {
            // Three gates on [input, h], then the head on h.
            Some(h) => {
                let input = widest(&|k| k.obs_dim() + k.action_outputs() + 2);
                3 * (input + h + 1) * h + count([&[h][..], &a.policy_hidden, &[outputs]].concat())
            }
            None => enc + count(pol) + film + probe,
        };
        if params > MAX_PARAMS {
            return Err(format!(
                "agent: {params} parameters is more than the supported {MAX_PARAMS}; use smaller \
                 encoder_hidden / policy_hidden / probe_hidden"
            ));
        }
        Ok(())
    }
}
