//! `agent`: the probe, the encoder and the policy.

use serde::{Deserialize, Serialize};

use super::check::{at_least_one, at_most, positive};
use super::MAX_PARAMS;
use crate::nn::Activation;

/// How the 15 probe actions are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbePolicy {
    /// Uniformly random left/right.
    #[default]
    Random,
    /// The current policy, given an all-zero context.
    ZeroContext,
}

/// Whether the policy gets the encoder's context.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContextKind {
    /// `z = encoder(probe)`, trained jointly (the method).
    #[default]
    Learned,
    /// `z = 0` always: a context-free baseline trained the same way.
    None,
}

/// Shape of the encoder and policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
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
    /// Scale of the encoder's final-layer initial weights (small: `z` starts near 0 and carries
    /// only what training puts into it).
    pub encoder_head_init: f64,
    /// `"learned"` (the method) or `"none"` (a context-free baseline: `z` is always 0).
    pub context: ContextKind,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            probe_steps: 15,
            latent_dim: 8,
            encoder_hidden: vec![64, 64],
            policy_hidden: vec![64, 64],
            activation: Activation::Tanh,
            probe_policy: ProbePolicy::Random,
            encoder_head_init: 0.1,
            context: ContextKind::Learned,
        }
    }
}

impl AgentConfig {
    /// Sizes in range and the networks within [`MAX_PARAMS`].
    pub fn validate(&self) -> std::result::Result<(), String> {
        let a = self;
        at_least_one("agent.probe_steps", a.probe_steps)?;
        at_most("agent.probe_steps", a.probe_steps, 1000)?;
        at_least_one("agent.latent_dim", a.latent_dim)?;
        at_most("agent.latent_dim", a.latent_dim, 1024)?;
        positive("agent.encoder_head_init", a.encoder_head_init)?;
        for (path, widths) in [
            ("agent.encoder_hidden", &a.encoder_hidden),
            ("agent.policy_hidden", &a.policy_hidden),
        ] {
            at_most(&format!("{path} (number of layers)"), widths.len(), 16)?;
            for (i, &w) in widths.iter().enumerate() {
                at_least_one(&format!("{path}[{i}]"), w)?;
                at_most(&format!("{path}[{i}]"), w, 4096)?;
            }
        }
        let count = |sizes: Vec<usize>| sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum::<usize>();
        let enc = [
            vec![a.probe_steps * crate::data::FEATURES_PER_STEP],
            a.encoder_hidden.clone(),
            vec![a.latent_dim],
        ]
        .concat();
        let pol = [vec![4 + a.latent_dim], a.policy_hidden.clone(), vec![2]].concat();
        let params = count(enc) + count(pol);
        if params > MAX_PARAMS {
            return Err(format!(
                "agent: {params} parameters is more than the supported {MAX_PARAMS}; use smaller \
                 encoder_hidden / policy_hidden"
            ));
        }
        Ok(())
    }
}
