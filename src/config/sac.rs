//! `train.sac`: the soft actor-critic's settings (`train.algorithm = "sac"` only: with another
//! algorithm the section must be absent).

use serde::{Deserialize, Serialize};

use super::check::{at_least_one, at_most, positive};

/// SAC's own settings. The actor is the agent's policy (its learning rate is
/// `train.learning_rate`); the twin critics, their targets, the temperature α and the encoder
/// (trained by the critics' loss, as PEARL's is) step with `critic_learning_rate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden widths of each critic `[s, z, a] → … → 1` (discrete: `[s, z] → … → |A|`).
    pub critic_hidden: Vec<usize>,
    /// Transitions the replay buffer keeps (the oldest are dropped first).
    pub replay_size: usize,
    /// Transitions per gradient step, drawn uniformly from the replay buffer.
    pub batch_size: usize,
    /// Gradient steps per environment step of the episodes proper (probes excluded).
    pub updates_per_step: f64,
    /// Transitions in the replay buffer before the first gradient step.
    pub learning_starts: usize,
    /// Polyak step of the target critics after every gradient step, in (0, 1].
    pub tau: f64,
    /// Adam step size of the critics, the encoder and α.
    pub critic_learning_rate: f64,
    /// PEARL's meta-batch: episodes drawn per gradient step, each encoded once (one z, one
    /// posterior sample) for `batch_size / meta_batch` of its transitions (null: every
    /// transition drawn on its own with its episode's context). Must divide `batch_size`.
    /// Left out of a written config while null: runs from before it keep their bytes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub meta_batch: Option<usize>,
    /// Where a replayed episode's encoder input comes from: its own probe (`"probe"`), or, as
    /// PEARL trains, `context_size` transitions drawn from the `context_buffer` most recent of
    /// its task (`"recent"`; a task is a training variant with fixed parameters). Left out of
    /// a written config at its default, as the two below.
    #[serde(skip_serializing_if = "SacContext::is_probe")]
    pub context: SacContext,
    /// Transitions per drawn context (null: `agent.probe_steps`, the probe's size, which
    /// evaluation encodes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub context_size: Option<usize>,
    /// The most recent transitions (probes' and episodes') kept per task for its contexts.
    #[serde(skip_serializing_if = "is_default_context_buffer")]
    pub context_buffer: usize,
    /// The entropy α is tuned towards (null: −1 per action dimension for a continuous action,
    /// 0.98 · ln |A| for a discrete one, Christodoulou's choice).
    pub target_entropy: Option<f64>,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            critic_hidden: vec![64, 64],
            replay_size: 100_000,
            batch_size: 128,
            updates_per_step: 1.0,
            learning_starts: 1000,
            tau: 0.005,
            critic_learning_rate: 1e-3,
            meta_batch: None,
            context: SacContext::Probe,
            context_size: None,
            context_buffer: DEFAULT_CONTEXT_BUFFER,
            target_entropy: None,
        }
    }
}

/// `train.sac.context`: what the encoder reads for a replayed episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SacContext {
    /// The episode's own probe.
    #[default]
    Probe,
    /// A draw from its task's most recent transitions (PEARL's per-task encoder buffer).
    Recent,
}

impl SacContext {
    fn is_probe(&self) -> bool {
        *self == SacContext::Probe
    }
}

/// `train.sac.context_buffer`'s default: PEARL's prior-collection steps per task and iteration.
pub const DEFAULT_CONTEXT_BUFFER: usize = 400;

fn is_default_context_buffer(n: &usize) -> bool {
    *n == DEFAULT_CONTEXT_BUFFER
}

/// Most numbers the recent contexts may hold, in the rings or in one gradient step's drawn
/// contexts (8 bytes each): a typo must not exhaust memory.
const MAX_CONTEXT_NUMBERS: usize = 100_000_000;

impl SacConfig {
    pub(crate) fn is_default(&self) -> bool {
        *self == SacConfig::default()
    }

    /// Every setting in range (checked whatever the algorithm, so a typo is caught early).
    pub fn validate(&self) -> std::result::Result<(), String> {
        let s = self;
        at_most(
            "train.sac.critic_hidden (number of layers)",
            s.critic_hidden.len(),
            16,
        )?;
        for (i, &w) in s.critic_hidden.iter().enumerate() {
            at_least_one(&format!("train.sac.critic_hidden[{i}]"), w)?;
            at_most(&format!("train.sac.critic_hidden[{i}]"), w, 4096)?;
        }
        at_least_one("train.sac.replay_size", s.replay_size)?;
        at_most("train.sac.replay_size", s.replay_size, 10_000_000)?;
        if s.learning_starts > s.replay_size {
            return Err(format!(
                "train.sac.learning_starts: {} transitions before the first gradient step, but \
                 train.sac.replay_size keeps only {}: training would never start",
                s.learning_starts, s.replay_size
            ));
        }
        at_least_one("train.sac.batch_size", s.batch_size)?;
        at_most("train.sac.batch_size", s.batch_size, 65_536)?;
        if let Some(k) = s.meta_batch {
            at_least_one("train.sac.meta_batch", k)?;
            if !s.batch_size.is_multiple_of(k) {
                return Err(format!(
                    "train.sac.meta_batch: {k} episodes do not divide train.sac.batch_size {} \
                     transitions evenly; choose a divisor of {}",
                    s.batch_size, s.batch_size
                ));
            }
        }
        if let Some(n) = s.context_size {
            at_least_one("train.sac.context_size", n)?;
            at_most("train.sac.context_size", n, 4096)?;
        }
        at_least_one("train.sac.context_buffer", s.context_buffer)?;
        at_most("train.sac.context_buffer", s.context_buffer, 1_000_000)?;
        if s.context == SacContext::Probe {
            let set = [
                ("context_size", s.context_size.is_some()),
                // (Its default written out is accepted: it reads as it is left out.)
                ("context_buffer", s.context_buffer != DEFAULT_CONTEXT_BUFFER),
            ];
            if let Some((name, _)) = set.iter().find(|(_, on)| *on) {
                return Err(format!(
                    "train.sac.{name}: a setting of the contexts drawn from recent \
                     transitions, and train.sac.context is \"probe\"; set train.sac.context = \
                     \"recent\" or remove train.sac.{name}"
                ));
            }
        }
        positive("train.sac.updates_per_step", s.updates_per_step)?;
        if s.updates_per_step > 64.0 {
            return Err(format!(
                "train.sac.updates_per_step: {} is larger than the supported maximum 64",
                s.updates_per_step
            ));
        }
        if !(s.tau > 0.0 && s.tau <= 1.0) {
            return Err(format!("train.sac.tau: {} must be in (0, 1]", s.tau));
        }
        positive("train.sac.critic_learning_rate", s.critic_learning_rate)?;
        if let Some(h) = s.target_entropy {
            if !h.is_finite() {
                return Err(format!(
                    "train.sac.target_entropy: {h} must be a finite number (or null)"
                ));
            }
        }
        Ok(())
    }
}

use super::{AlgorithmKind, Config, ContextKind, EncoderKind, Method, ProbePolicy, TrainConfig};

impl Config {
    /// `train.sac.context = "recent"` needs contexts of any size, of transitions in any order
    /// (a set or PEARL encoder on a learned context), and tasks a buffer can describe.
    fn validate_recent_context(&self) -> std::result::Result<(), String> {
        let a = &self.agent;
        let why = if a.method != Method::Context || a.context != ContextKind::Learned {
            Some("a learned context (agent.context \"learned\", agent.method \"context\")")
        } else if !matches!(a.encoder, EncoderKind::Set | EncoderKind::Pearl) {
            Some("an encoder that reads a set of transitions (agent.encoder \"set\" or \"pearl\")")
        } else {
            None
        };
        if let Some(needs) = why {
            return Err(format!(
                "train.sac.context: \"recent\" draws transitions for {needs}; use \
                 train.sac.context = \"probe\" or change the agent"
            ));
        }
        let variants = self.variants(true, false);
        if let Some(v) = variants.iter().find(|v| !v.ranges.is_empty()) {
            return Err(format!(
                "train.sac.context: \"recent\" keeps each training variant's recent \
                 transitions as its task's, and train variant \"{}\" draws its parameters \
                 afresh every episode (a new task each time); give it fixed parameters or use \
                 train.sac.context = \"probe\"",
                v.name
            ));
        }
        // The rings (tasks × buffer) and one step's contexts (contexts × size) in numbers.
        let s = &self.train.sac;
        let per = a.probe_features.per_step(self.kind());
        let size = s.context_size.unwrap_or(a.probe_steps);
        let contexts = s.meta_batch.unwrap_or(s.batch_size);
        let rings = variants.len() * s.context_buffer * per;
        for (field, what, n) in [
            ("train.sac.context_buffer", "the tasks' rings", rings),
            (
                "train.sac.context_size",
                "one gradient step's contexts",
                contexts * size * per,
            ),
        ] {
            if n > MAX_CONTEXT_NUMBERS {
                return Err(format!(
                    "{field}: {what} would hold {n} numbers, more than {MAX_CONTEXT_NUMBERS}; \
                     lower it"
                ));
            }
        }
        Ok(())
    }

    /// SAC's section only with SAC; and under SAC, what it does not train yet is refused
    /// (RL², MAML, a learned probe, the context objectives and their warm-up) with the
    /// field named.
    pub(super) fn validate_sac(&self) -> std::result::Result<(), String> {
        let (a, t) = (&self.agent, &self.train);
        if t.algorithm != AlgorithmKind::Sac {
            if !t.sac.is_default() {
                return Err(format!(
                    "train.sac: SAC's settings, and train.algorithm is \"{}\"; set \
                     train.algorithm = \"sac\" or remove train.sac",
                    match t.algorithm {
                        AlgorithmKind::Ppo => "ppo",
                        _ => "reinforce",
                    }
                ));
            }
            return Ok(());
        }
        let refused = [
            (
                "agent.method",
                a.method == Method::Rl2,
                "agent.method \"rl2\"",
            ),
            (
                "agent.method",
                a.method == Method::Maml,
                "agent.method \"maml\"",
            ),
            (
                "agent.probe_policy",
                a.probe_policy == ProbePolicy::Learned,
                "a learned probe",
            ),
            (
                "train.aux_weight",
                t.aux_weight != 0.0,
                "a context objective",
            ),
            (
                "train.decoder_weight",
                t.decoder_weight != 0.0,
                "a context objective",
            ),
            (
                "train.reward_decoder_weight",
                t.reward_decoder_weight != 0.0,
                "a context objective",
            ),
            (
                "train.context_warmup_updates",
                t.context_warmup_updates != 0,
                "a context warm-up",
            ),
            (
                "train.policy_gradient_to_encoder",
                !t.policy_gradient_to_encoder,
                "stopping the gradient at z (SAC's encoder learns from the critics' loss)",
            ),
        ];
        if let Some((field, _, what)) = refused.iter().find(|(_, on, _)| *on) {
            return Err(format!(
                "{field}: train.algorithm \"sac\" does not train {what} yet; remove {field} \
                 (or set it to its default)"
            ));
        }
        if t.sac.context == SacContext::Recent {
            self.validate_recent_context()?;
        }
        // The on-policy algorithms' settings mean nothing to SAC: refused, not ignored.
        let d = TrainConfig::default();
        let unused = [
            ("baseline", t.baseline != d.baseline),
            ("baseline_per_variant", t.baseline_per_variant),
            ("baseline_loo", t.baseline_loo),
            (
                "normalize_advantages",
                t.normalize_advantages != d.normalize_advantages,
            ),
            ("normalize_per_variant", t.normalize_per_variant),
            ("equal_variant_weight", t.equal_variant_weight),
            ("entropy_coef", t.entropy_coef != d.entropy_coef),
            ("grad_clip", t.grad_clip != d.grad_clip),
            ("value_hidden", t.value_hidden != d.value_hidden),
            ("gae_lambda", t.gae_lambda != d.gae_lambda),
            ("ppo_epochs", t.ppo_epochs != d.ppo_epochs),
            ("minibatches", t.minibatches != d.minibatches),
            ("clip", t.clip != d.clip),
            ("value_coef", t.value_coef != d.value_coef),
            ("value_trains_encoder", t.value_trains_encoder),
        ];
        match unused.iter().find(|(_, on)| *on) {
            Some((name, _)) => Err(format!(
                "train.{name}: a setting of REINFORCE or PPO, and train.algorithm is \"sac\" \
                 (its entropy is tuned by α, it clips no gradient, its critics are \
                 train.sac.critic_hidden); remove train.{name}"
            )),
            None => Ok(()),
        }
    }
}
