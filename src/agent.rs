//! The agent: a context encoder (probe features → `z`) and a policy on `concat(state, z)`.
//!
//! By construction the agent never sees a variant's parameters: its inputs are probe features
//! ([`crate::probe`]) and observations, nothing else.

use crate::config::{AgentConfig, ContextKind};
use crate::nn::{argmax, Activation, Mat, Mlp, MlpCache, Params};
use crate::probe::{Probe, OBS_SCALE};
use crate::rng::Rng;
use rand::Rng as _;

/// CartPole's observation size.
pub const OBS_DIM: usize = 4;
/// Left, right.
pub const NUM_ACTIONS: usize = 2;

/// Greedy (argmax) or sampled actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionMode {
    Greedy,
    Sample,
}

/// Encoder and policy, trained jointly.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    /// `probe_steps · 9 → encoder_hidden… → latent_dim`, linear output.
    pub encoder: Mlp,
    /// `4 + latent_dim → policy_hidden… → 2` logits.
    pub policy: Mlp,
    probe_steps: usize,
    /// A baseline agent whose context is always zero (the encoder is never used).
    context_free: bool,
}

/// Forward-pass caches of both networks (one per concurrent use).
#[derive(Debug, Clone, Default)]
pub struct AgentCache {
    pub encoder: MlpCache,
    pub policy: MlpCache,
}

impl Agent {
    /// Fresh networks; the last layers start scaled by `cfg.encoder_head_init` and
    /// `policy_head_init`.
    pub fn new(cfg: &AgentConfig, policy_head_init: f64, rng: &mut Rng) -> Agent {
        let mut enc_sizes = vec![Probe::feature_len(cfg.probe_steps)];
        enc_sizes.extend(&cfg.encoder_hidden);
        enc_sizes.push(cfg.latent_dim);
        let mut pol_sizes = vec![OBS_DIM + cfg.latent_dim];
        pol_sizes.extend(&cfg.policy_hidden);
        pol_sizes.push(NUM_ACTIONS);
        let encoder = Mlp::new(&enc_sizes, cfg.activation, cfg.encoder_head_init, rng);
        let policy = Mlp::new(&pol_sizes, cfg.activation, policy_head_init, rng);
        Agent {
            encoder,
            policy,
            probe_steps: cfg.probe_steps,
            context_free: cfg.context == ContextKind::None,
        }
    }

    /// True for the context-free baseline (`agent.context = "none"`).
    pub fn context_free(&self) -> bool {
        self.context_free
    }

    /// An agent shaped by `cfg` with the given flat parameters (encoder first, then policy).
    pub fn from_flat(cfg: &AgentConfig, encoder: &[f64], policy: &[f64]) -> Result<Agent, String> {
        let mut rng = crate::rng::derive(0, crate::rng::Purpose::Init, 0, 0);
        let mut agent = Agent::new(cfg, 1.0, &mut rng);
        agent
            .encoder
            .set_flat_params(encoder)
            .map_err(|e| format!("encoder: {e} for sizes {:?}", agent.encoder.sizes()))?;
        agent
            .policy
            .set_flat_params(policy)
            .map_err(|e| format!("policy: {e} for sizes {:?}", agent.policy.sizes()))?;
        Ok(agent)
    }

    pub fn probe_steps(&self) -> usize {
        self.probe_steps
    }

    pub fn latent_dim(&self) -> usize {
        self.encoder.outputs()
    }

    pub fn activation(&self) -> Activation {
        self.policy.activation
    }

    pub fn new_cache(&self) -> AgentCache {
        AgentCache {
            encoder: self.encoder.new_cache(),
            policy: self.policy.new_cache(),
        }
    }

    /// The policy's input row: the scaled observation, then `z`.
    pub fn write_policy_input(obs: &[f64; 4], z: &[f64], row: &mut [f64]) {
        assert_eq!(row.len(), OBS_DIM + z.len(), "policy input width");
        for k in 0..OBS_DIM {
            row[k] = obs[k] / OBS_SCALE[k];
        }
        row[OBS_DIM..].copy_from_slice(z);
    }

    /// Contexts `(B, latent_dim)` for a batch of probe features `(B, probe_steps · 9)`.
    pub fn encode<'c>(&self, features: &Mat, cache: &'c mut MlpCache) -> &'c Mat {
        assert_eq!(
            features.cols(),
            self.encoder.inputs(),
            "encoder input width"
        );
        self.encoder.forward(features.view(), cache);
        if self.context_free {
            cache.output_mut().fill(0.0);
        }
        cache.output()
    }

    /// An action index from one row of logits: the one place actions are drawn. NaN logits
    /// give action 0 (the divergence guard then stops training on the NaN loss).
    pub fn choose(logits: &[f64], mode: ActionMode, rng: &mut Rng) -> usize {
        match mode {
            ActionMode::Greedy => argmax(logits),
            ActionMode::Sample => {
                // Two actions: P(right) = sigmoid(l1 − l0).
                let p_right = 1.0 / (1.0 + (logits[0] - logits[1]).exp());
                usize::from(rng.random::<f64>() < p_right)
            }
        }
    }
}

impl Params for Agent {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.encoder.visit_mut(f);
        self.policy.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.encoder.visit(f);
        self.policy.visit(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Sampled actions follow softmax(logits): frequencies within 4.5 standard errors of
    /// P(right) = sigmoid(l1 − l0), extremes without overflow, NaN harmless.
    #[test]
    fn sampled_actions_follow_the_softmax() {
        let mut rng = Rng::seed_from_u64(6);
        let n = 40_000;
        for logits in [
            [0.0f64, 0.0],
            [0.0, 1.0],
            [2.0, -1.0],
            [-3.0, 0.5],
            [5.0, 5.0],
        ] {
            let p = 1.0 / (1.0 + (logits[0] - logits[1]).exp());
            let rights = (0..n)
                .filter(|_| Agent::choose(&logits, ActionMode::Sample, &mut rng) == 1)
                .count();
            let frac = rights as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt();
            assert!(
                (frac - p).abs() < 4.5 * se + 1e-9,
                "{logits:?}: {frac} vs {p}"
            );
        }
        for _ in 0..100 {
            assert_eq!(
                Agent::choose(&[1000.0, -1000.0], ActionMode::Sample, &mut rng),
                0
            );
            assert_eq!(
                Agent::choose(&[-1000.0, 1000.0], ActionMode::Sample, &mut rng),
                1
            );
            assert_eq!(
                Agent::choose(&[f64::NAN, 0.0], ActionMode::Sample, &mut rng),
                0
            );
        }
        assert_eq!(Agent::choose(&[0.2, 0.1], ActionMode::Greedy, &mut rng), 0);
        assert_eq!(Agent::choose(&[0.1, 0.2], ActionMode::Greedy, &mut rng), 1);
    }
}
